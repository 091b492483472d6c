# The paper's 5-bone chain, "abrupt head turn": hierarchical keyframe offset.
version: 1
input: data/chain5.blend
output: out/chain5_offset.blend
report: out/chain5_offset.report.json
armature: Rig
action: HeadTurn
chains:
  neck: {root: chain.000}
pipeline:
  - pass: offset
    preset: ease_out
    base_delay: 2.0
