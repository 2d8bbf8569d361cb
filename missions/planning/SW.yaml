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
# d_min 7.5 cm: Table 5.1's 5 cm and 2.5 cm more for the fast swing. 30 nodes are 0.25 s apart while the cable
# swings fast, so the margin is imposed at 4 points inside every interval too; the exact clearance on a fine
# resampling then keeps it within 1 cm (7.45 cm measured; with 2 points it dipped to 5.8 cm)
d_min: 0.075
solver: {max_iter: 3000, obstacle_checks_per_interval: 4}
