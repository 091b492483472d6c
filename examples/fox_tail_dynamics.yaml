# Dynamics on a tail nobody animated: the Khronos glTF Fox (examples/data/CREDITS.md) with every
# key of its 3 tail bones removed (scenes.build_fox_untailed). Its "Run" cycle (0-28 at 24 fps)
# moves the hips; the tail follows them as a spring chain, starting from the loop's steady state,
# so the 28-frame cycle still loops without a seam. Picture: examples/plot_tail.py.
version: 1
input: data/fox_untailed.blend
output: out/fox_tail_dynamics.blend
report: out/fox_tail_dynamics.report.json
armature: root
action: Run
chains:
  tail: {root: b_Tail01_012}   # b_Tail01_012 -> b_Tail02_013 -> b_Tail03_014, no keys
colliders:
  legs:   # the hind legs' thighs, so the tail never swings through them (metres: Unit Scale 0.01)
    - {bone: b_LeftLeg01_015, offset: [0, 0.1, 0], tail: [0, 0.3, 0], radius: 0.06}
    - {bone: b_RightLeg01_019, offset: [0, 0.1, 0], tail: [0, 0.3, 0], radius: 0.06}
pipeline:
  - pass: dynamics
    preset: tail
    colliders: [legs]
    cyclic: true
