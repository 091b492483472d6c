# A 24-frame walk-cycle swing looped with a Cycles modifier ('WalkLoop'): offset wraps keys
# around the loop, and the spring starts from its periodic steady state, so frame 25 flows
# into frame 1. The report gives passes[1].chains.arm.seam_error (target <= 1e-4).
version: 1
input: ../data/chain5_walkloop.blend  # chain5 playing WalkLoop
output: ../out/issue6_walk_loop_msd.blend
report: ../out/issue6_walk_loop_msd.report.json
armature: Rig
action: WalkLoop
chains:
  arm: {root: chain.000}
pipeline:
  - {pass: offset, preset: linear, base_delay: 1.0}
  - {pass: msd, preset: hair}
