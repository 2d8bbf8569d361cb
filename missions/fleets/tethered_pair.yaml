# Dissertation Fig. 7.6: a tethered pair. A 4 m, 10-link hose (0.4 kg) runs from a spool on a 0.5 m stand at the
# origin to q1, which holds its middle (joint 5), and on to q2, which holds its end (joint 10). Both fly without
# grippers. A wall at x = 2 m has a 1 m wide window (y in [-0.5, 0.5] m, z in [0.4, 1.7] m). The hose starts on the
# ground in arcs between the spool, q1 and q2.
name: tethered_pair
vehicles:
  - name: q1
    gripper: null
    initial: {position: [1.1, 0.0, 0.03]}
  - name: q2
    gripper: null
    initial: {position: [1.1, 1.3, 0.03]}
world:
  hoses:
    - name: tether
      links: 10
      length: 4.0
      mass: 0.4
      tether: [0.0, 0.0, 0.5]
      held_by:
        - {vehicle: q1, joint: 5}
        - {vehicle: q2, joint: 10}
  obstacles:
    - {name: wall_left, size: [0.1, 2.0, 2.2], position: [2.0, -1.5, 1.1]}
    - {name: wall_right, size: [0.1, 2.0, 2.2], position: [2.0, 1.5, 1.1]}
    - {name: sill, size: [0.1, 1.0, 0.4], position: [2.0, 0.0, 0.2]}
    - {name: lintel, size: [0.1, 1.0, 0.5], position: [2.0, 0.0, 1.95]}
seed: 11
