# §5.4 MW, mode-guided window task (Fig. 5.5): the SW wall and opening, 30 nodes, no guidance but the tension cost
# R0 of (5.12) raised on the middle nodes (low, high, low), so the optimiser chooses taut → slack → taut: the
# quadrotor closes in on the payload (l < l0) while the two pass the opening. The default guess starts those
# nodes slack (T = 0, l = l0/2).
name: MW
start: [-2.0, 0.0, 1.8]
goal: [2.0, 0.0, 1.8]
nodes: 30
obstacles:
  - {name: below, box: {lower: [-0.1, -4.0, -0.5], upper: [0.1, 4.0, 1.5]}}
  - {name: above, box: {lower: [-0.1, -4.0, 2.5], upper: [0.1, 4.0, 5.0]}}
  - {name: left, box: {lower: [-0.1, 1.0, 1.5], upper: [0.1, 4.0, 2.5]}}
  - {name: right, box: {lower: [-0.1, -4.0, 1.5], upper: [0.1, -1.0, 2.5]}}
cost: {R0: 1.0, R0_schedule: [{from_node: 12, R0: 100.0}, {from_node: 18, R0: 1.0}]}
workspace: {lower: [-3.0, -3.0, 0.1], upper: [3.0, 3.0, 4.0]}
# d_min 7.5 cm: Table 5.1's 5 cm and 2.5 cm more for the fast swing. 30 nodes are 0.25 s apart while the cable
# swings fast, so the margin is imposed at 4 points inside every interval too; the exact clearance on a fine
# resampling then keeps it within 1 cm (7.42 cm measured; with 2 points it dipped to 5.8 cm)
d_min: 0.075
solver: {max_iter: 3000, obstacle_checks_per_interval: 4}
