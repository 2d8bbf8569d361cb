# Four quadrotors grasp a board by the steel plates at its corners, lift it, carry it 1 m by the centralized
# controller (§6.4) with the CBF-QP of §6.5 on, set it down, let go and land.
name: four_corners
fleet: fleets/four_corners.yaml
controllers:
  payload: geopd
safety:
  cbf: true
  delta: 0.6
steps:
  - takeoff: {height: 1.3}
  - parallel:
      - grasp: {vehicle: q1, target: board/c1}
      - grasp: {vehicle: q2, target: board/c2}
      - grasp: {vehicle: q3, target: board/c3}
      - grasp: {vehicle: q4, target: board/c4}
  - lift: {payload: board, by: [q1, q2, q3, q4], height: 0.5}
  - carry: {payload: board, by: [q1, q2, q3, q4], path: {spline: {by: [1.0, 0.0, 0.0], duration: 6.0}}}
  - place: {payload: board, by: [q1, q2, q3, q4]}
  - release: {vehicles: [q1, q2, q3, q4]}
  - land: {}
