# Table 3.2: a 0.2 kg weight fixed to the quadrotor at [0.1, 0.1, 0.1] m (body frame) moves its centre of mass. The
# ground station knows the weight's mass (it was weighed: `model`) but not where it sits, and its position control is
# (3.40) without adaptation, as in §3.5, so the moment of the offset weight is the autopilot's to take up: its
# geometric L1 (§3.3, parameter L1_EN, on by default) estimates it (the L1 plot: θ̂ ≈ (−0.2, 0.2, 0) N·m = m g r).
# The drone hovers, then flies the speed-ramped circle (3.49), shortened, once with L1 and once without; the
# summary's "tracks" compare the position errors, as the ground station saw them and by the world's truth.
name: l1_offset_mass
fleet:
  name: solo_offset_mass
  vehicles:
    - name: q1
      initial: {position: [0.0, 0.0, 0.03]}
  world:
    faults:
      - {at: 0.0, kind: added_mass, target: q1, mass: 0.2, offset: [0.1, 0.1, 0.1]}
  seed: 4
model:
  q1: {carried_mass: 0.2}  # the weight, as weighed; its place is the unknown
steps:
  - takeoff: {height: 1.5}
  - params: {vehicle: q1, set: {L1_EN: 1}}
  - wait: {seconds: 4.0, label: hover with L1}
  - track: {vehicle: q1, label: "circle (3.49), L1 on", path: {circle: {radius: 1.0, a: 2.0, c: 0.6, duration: 16.0}}}
  - params: {vehicle: q1, set: {L1_EN: 0}}
  - wait: {seconds: 4.0, label: hover without L1}
  - track: {vehicle: q1, label: "circle (3.49), L1 off", path: {circle: {radius: 1.0, a: 2.0, c: 0.6, duration: 16.0}}}
  - land: {}
