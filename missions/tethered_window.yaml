# Dissertation Fig. 7.6 (§7.6, "Passing through windows"): a tethered pair (fleets/tethered_pair.yaml). q1 holds
# the middle of the hose and supports it while q2, at its end, flies through the window in the wall at x = 2 m;
# the hose's shape is held all along by the LQR of §7.4 on the tethered cable (Remark 7.4).
name: tethered_window
fleet: fleets/tethered_pair.yaml
controllers:
  position_l1: true  # the take-off lifts part of the hose, a weight π_Q does not model
steps:
  - takeoff: {height: 1.2, duration: 4.0}
  - hose: {label: line up before the window, hose: tether, to: {q1: [1.1, 0.0, 1.4], q2: [1.7, 0.0, 1.2]},
           duration: 5.0, hold: 2.0}
  - hose: {label: q2 through the window with q1 supporting the hose, hose: tether,
           to: {q1: [1.1, 0.0, 1.4], q2: [2.9, 0.0, 1.2]}, duration: 8.0, hold: 3.0}
  - land: {}
