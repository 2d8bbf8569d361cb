# Chapter 5 flown with a payload: the solo vehicle grasps the cube, lifts it and carries it along the collocation
# planner's path over a crate (missions/planning/solo_carry.yaml, solved when the mission is loaded), sets it down,
# lets go and lands. The truth recording shows whether the cube touched the crate
# (tests/missions/test_planned_mission.py).
name: planned_carry
fleet:
  name: solo_carry
  vehicles:
    - name: q1
      initial: {position: [-0.7, 0.0, 0.03]}
  world:
    payloads:
      - {name: cube, shape: cube, initial: {position: [2.0, 0.0, 0.05]}}
    obstacles:
      - {name: crate, size: [0.3, 0.8, 0.4], position: [1.0, 0.0, 0.2]}
  seed: 3
controllers:
  payload: geopd
steps:
  - takeoff: {height: 1.5}
  - goto: {vehicle: q1, position: [2.0, 0.0, 1.5]}
  - grasp: {vehicle: q1, target: cube/top}
  - lift: {payload: cube, by: [q1], height: 0.5}
  - carry: {payload: cube, by: [q1], path: {planned: planning/solo_carry.yaml}}
  - place: {payload: cube, by: [q1]}
  - release: {vehicles: [q1]}
  - land: {}
