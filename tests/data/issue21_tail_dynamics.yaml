# Issue 21 case 8: dynamics on an unkeyed tail (channels created in each bone's rotation mode: quaternion, XYZ,
# ZXY, axis-angle), for the version fixtures (make_issue21_fixtures.py).
version: 1
armature: Rig
action: Swing
chains:
  tail: [tail.000, tail.001, tail.002, tail.003]
colliders:
  hips:
    - {bone: body, offset: [0.0, -0.12, -0.45], radius: 0.12}
pipeline:
  - pass: dynamics
    preset: tail
    colliders: [hips]
