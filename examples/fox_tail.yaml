# A real rig: the Khronos glTF Fox (examples/data/CREDITS.md), its 3-bone tail in the
# "Survey" action (the fox looks around; 0-82 at 24 fps, quaternion bones).
version: 1
input: data/fox.blend
output: out/fox_tail.blend
report: out/fox_tail.report.json
armature: root
action: Survey
chains:
  tail: {root: b_Tail01_012}
pipeline:
  - pass: msd
    preset: tail
  - pass: offset
    preset: ease_out
    base_delay: 1.5
