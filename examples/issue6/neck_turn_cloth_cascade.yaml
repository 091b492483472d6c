# Abrupt head turn, msd cloth with `mode: cascade`: each bone is driven by its parent's simulated
# motion (target_i = x_i + p_{i-1} - x_{i-1}), so the lag grows bone by bone; the report's
# passes[0].chains.neck.lag_frames lists it. Cloth (damping ratio 0.58) hardly compounds resonance;
# lighter springs (hair, tail) whip at the tip and say so in a warning.
version: 1
input: ../data/chain5.blend
output: ../out/issue6_neck_turn_cloth_cascade.blend
report: ../out/issue6_neck_turn_cloth_cascade.report.json
armature: Rig
action: HeadTurn
frame_range: [1, 120]
reference: {action: HeadTurn_ref}
chains:
  neck: {root: chain.000}
pipeline:
  - {pass: msd, preset: cloth, mode: cascade}
