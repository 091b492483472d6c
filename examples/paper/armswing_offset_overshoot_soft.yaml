# Paper Table 3 scenario "walk cycle arm swing, offset + overshoot soft" on the 5-bone chain (examples/README.md).
version: 1
input: ../data/chain5_armswing.blend  # chain5 playing ArmSwing
output: ../out/armswing_offset_overshoot_soft.blend
report: ../out/armswing_offset_overshoot_soft.report.json
armature: Rig
action: ArmSwing
frame_range: [1, 120]
reference: {action: ArmSwing_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: offset, preset: linear}
  - {pass: overshoot, preset: soft}
