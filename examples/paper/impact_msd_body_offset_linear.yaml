# Paper Table 3 scenario "impact reaction, msd body + offset linear" on the 5-bone chain (examples/README.md).
version: 1
input: ../data/chain5_impact.blend  # chain5 playing Impact
output: ../out/impact_msd_body_offset_linear.blend
report: ../out/impact_msd_body_offset_linear.report.json
armature: Rig
action: Impact
frame_range: [1, 250]
reference: {action: Impact_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: msd, preset: body}
  - {pass: offset, preset: linear}
