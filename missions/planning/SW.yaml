# §5.4 SW, state-guided window task (Fig. 5.4b): a 0.2 m thick wall at x = 0 with a 2 m wide, 1 m tall opening
# (z 1.5…2.5) — lower than the hanging system (l0 + ε_z = 1.147 m) — and, as in the text, 30 nodes and at node 15
# the payload inside the open space S = [−0.5, 0.5] × [−1, 1] × [1.5, 2.5] with the swing angle α ≥ π/4.
name: SW
start: [-2.0, 0.0, 1.7]
goal: [2.0, 0.0, 1.7]
nodes: 30
obstacles:
  - {name: below, box: {lower: [-0.1, -4.0, -0.5], upper: [0.1, 4.0, 1.5]}}
  - {name: above, box: {lower: [-0.1, -4.0, 2.5], upper: [0.1, 4.0, 5.0]}}
  - {name: left, box: {lower: [-0.1, 1.0, 1.5], upper: [0.1, 4.0, 2.5]}}
  - {name: right, box: {lower: [-0.1, -4.0, 1.5], upper: [0.1, -1.0, 2.5]}}
guides:
  - {node: 15, payload: {lower: [-0.5, -1.0, 1.5], upper: [0.5, 1.0, 2.5]}, swing_min_deg: 45}
workspace: {lower: [-3.0, -3.0, 0.1], upper: [3.0, 3.0, 4.0]}
# 30 nodes are 0.25 s apart while the cable swings fast: the margin is imposed at 2 points inside every interval
# and raised to 7.5 cm there, so that the exact clearance on a fine resampling keeps Table 5.1's 5 cm
d_min: 0.075
solver: {max_iter: 3000, obstacle_checks_per_interval: 2}
