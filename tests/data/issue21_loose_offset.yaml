# Issue 21 case 8: offset on an action nothing ever played in 4.2 (made by a script: no ID type, so Blender >= 4.4
# gives it a slot of no ID type, 'XXLegacy Slot'), for the version fixtures (make_issue21_fixtures.py).
version: 1
armature: Rig
action: Loose
chains:
  neck: {root: chain.000}
pipeline:
  - pass: offset
    preset: ease_out
    base_delay: 2.0
