# Dissertation §7.5 in the lab: two quadrotors hold the ends of a 1 m, 10-link hose (fleets/two_hose.yaml), lift it
# off the ground, bring it to §7.5's setpoint (ends 0.6 m apart), carry it 2.2 m to B and hold it there, the hose's
# shape held by the finite-horizon LQR of §7.4 on the cable with the quadrotors' thrust vectors as inputs.
name: hose_two_drones
fleet: fleets/two_hose.yaml
controllers:
  position_l1: true  # the take-off lifts part of the hose, a weight π_Q does not model
steps:
  - takeoff: {height: 1.5, duration: 4.0}
  - hose: {hose: hose, to: {q1: [0.0, 0.0, 1.5], q2: [0.6, 0.0, 1.5]}, duration: 2.0, hold: 2.0}
  - hose: {hose: hose, to: {q1: [2.0, 1.0, 1.5], q2: [2.6, 1.0, 1.5]}, duration: 6.0, hold: 3.0}
  - land: {}
