# Two quadrotors holding the ends of a 1 m, 10-link hose (dissertation §7.5: n = 10, I = {0, 10}, l_i = 0.1 m; the
# hose here is 0.33 kg, 30 g per joint, for the lab's 750 g quadrotors). They fly without grippers: each one's centre
# of mass is the hose joint it holds. The hose starts on the ground in an arc between them.
name: two_hose
vehicles:
  - name: q1
    gripper: null
    initial: {position: [0.0, 0.0, 0.03]}
  - name: q2
    gripper: null
    initial: {position: [0.8, 0.0, 0.03], yaw_deg: 180}
world:
  hoses:
    - name: hose
      links: 10
      length: 1.0
      mass: 0.33
      held_by:
        - {vehicle: q1, joint: 0}
        - {vehicle: q2, joint: 10}
seed: 7
