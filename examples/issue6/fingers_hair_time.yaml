# Relaxed fingers, msd hair with `solver: time`: the hair preset as a spring in seconds
# (2.56 Hz, damping ratio 0.12, from its per-frame poles at 24 fps), so the motion is the
# same at any scene frame rate. At 24 fps it trails the paper's per-frame spring by about a frame.
version: 1
input: ../data/chain5_fingers.blend  # chain5 playing Fingers
output: ../out/issue6_fingers_hair_time.blend
report: ../out/issue6_fingers_hair_time.report.json
armature: Rig
action: Fingers
frame_range: [1, 250]
reference: {action: Fingers_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: msd, preset: hair, solver: time}
