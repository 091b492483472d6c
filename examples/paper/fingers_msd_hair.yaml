# Paper Table 3 scenario "relaxed fingers, msd hair" on the 5-bone chain (examples/README.md).
version: 1
input: ../data/chain5_fingers.blend  # chain5 playing Fingers
output: ../out/fingers_msd_hair.blend
report: ../out/fingers_msd_hair.report.json
armature: Rig
action: Fingers
frame_range: [1, 250]
reference: {action: Fingers_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: msd, preset: hair}
