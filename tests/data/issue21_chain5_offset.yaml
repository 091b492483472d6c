# Issue 21 case 8: the demo's config (examples/chain5_offset.yaml) for the version fixtures. make_issue21_fixtures.py
# applies it with -i/-o; the tests pass their own paths the same way.
version: 1
armature: Rig
action: HeadTurn
chains:
  neck: {root: chain.000}
pipeline:
  - pass: offset
    preset: ease_out
    base_delay: 2.0
