"""The passes: pure functions ``(curves, params, ...) -> (new curves, stats)``.

No pass imports bpy or mutates its input curves.
"""
