# Impact reaction, msd body with `keys: sparse`: the per-frame simulation fitted back to a few
# Bezier keys (at the extrema, ALIGNED handles of free length) within 0.001 rad. The report's passes[0].chains.chain.sparse
# gives the key count and the max / RMS error against the per-frame result.
version: 1
input: ../data/chain5_impact.blend  # chain5 playing Impact
output: ../out/issue6_impact_body_sparse.blend
report: ../out/issue6_impact_body_sparse.report.json
armature: Rig
action: Impact
frame_range: [1, 250]
reference: {action: Impact_ref}
chains:
  chain: {root: chain.000}
pipeline:
  - {pass: msd, preset: body, keys: sparse, tolerance: 0.001}
