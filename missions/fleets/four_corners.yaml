# Four quadrotors and a 1.6 m × 1.2 m board with a steel plate near each corner, listed in the file (plates of a
# payload's own, with their sizes); each vehicle starts outside the corner it grasps, facing the board's centre.
name: four_corners
vehicles:
  - name: q1
    initial: {position: [1.4, 1.05, 0.03], yaw_deg: -143}
  - name: q2
    initial: {position: [-1.4, 1.05, 0.03], yaw_deg: -37}
  - name: q3
    initial: {position: [-1.4, -1.05, 0.03], yaw_deg: 37}
  - name: q4
    initial: {position: [1.4, -1.05, 0.03], yaw_deg: 143}
world:
  payloads:
    - name: board
      shape: box
      size: [1.6, 1.2, 0.02]
      mass: 0.6
      initial: {position: [0.0, 0.0, 0.01]}
      plates:
        - {name: c1, position: [0.7, 0.5, 0.01], size: [0.1, 0.1]}
        - {name: c2, position: [-0.7, 0.5, 0.01], size: [0.1, 0.1]}
        - {name: c3, position: [-0.7, -0.5, 0.01], size: [0.1, 0.1]}
        - {name: c4, position: [0.7, -0.5, 0.01], size: [0.1, 0.1]}
seed: 4
