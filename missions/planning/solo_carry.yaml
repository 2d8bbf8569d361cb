# A planned carry for the simulated lab's solo vehicle (missions/planned_carry.yaml flies it): the gripper holding
# the 10 cm cube (0.11 + 0.15 kg on the 0.80 m cable) from above the cube's pick-up spot over a 0.4 m crate to the
# far side. The plan's load is the gripper (the cable end); the cube hangs 0.12 m below it, which d_min covers with
# the payload controller's tracking error. Vehicle and bounds as solo_wall.yaml.
name: solo_carry
vehicle:
  m_Q: 0.75
  m_L: 0.26
  l0: 0.8
  half_width: 0.22
  height_margin: 0.08
  derivative_bounds: [1.2, 3.0, 15.0, 100.0, 800.0, 6000.0]
start: [2.0, 0.0, 0.62]
goal: [0.0, 0.0, 0.62]
nodes: 50
obstacles:
  - {name: crate, box: {center: [1.0, 0.0, 0.2], size: [0.3, 0.8, 0.4]}}
d_min: 0.25
workspace: {lower: [-1.0, -2.0, 0.3], upper: [3.0, 2.0, 2.2]}
