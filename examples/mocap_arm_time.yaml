# Real mocap: CMU subject 131 "start, hop, stop" (examples/data/CREDITS.md), 120 fps, one key
# per frame, Euler joints in BVH order (ZXY / ZYX). The left arm and the spine get follow-through
# from the time-domain spring (the tail preset in seconds), so 120 fps behaves like 24 fps would.
version: 1
input: data/mocap.blend
output: out/mocap_arm_time.blend
report: out/mocap_arm_time.report.json
armature: Mocap
action: Hop
chains:
  arm_L: [LeftShoulder, LeftElbow, LeftWrist, lhand]
  spine: {root: lowerback, end: Head}
pipeline:
  - {pass: msd, preset: tail, solver: time}
