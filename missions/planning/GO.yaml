# §5.4 GO, guided obstacle avoidance (Fig. 5.6b, "with lateral waypoint guidance"): the VO cube of Fig. 5.2, and a
# payload waypoint beside it at the middle node that makes the system go round the cube instead of over it.
name: GO
start: [-2.0, 0.0, 1.0]
goal: [2.0, 0.0, 1.0]
nodes: 50
obstacles:
  - {name: cube, box: {center: [0.0, 0.0, 0.5], size: [1.0, 1.0, 1.0]}}
waypoints:
  - {position: [0.0, 1.0, 0.6], node: 25, tolerance: 0.1, target: payload}
d_min: 0.05
workspace: {lower: [-3.0, -3.0, 0.1], upper: [3.0, 3.0, 3.0]}
