# Paper Table 3 scenario "quick bow & rise, offset ease_in" on the 5-bone chain (examples/README.md).
version: 1
input: ../data/chain5_bowrise.blend  # chain5 playing BowRise
output: ../out/bowrise_offset_ease_in.blend
report: ../out/bowrise_offset_ease_in.report.json
armature: Rig
action: BowRise
frame_range: [1, 120]
reference: {action: BowRise_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: offset, preset: ease_in}
