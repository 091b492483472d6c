"""The passes: pure functions ``(curves, params, ...) -> (new curves, stats)``, one module each.

No pass imports bpy or mutates its input curves. ``PASSES`` is the one table of
them (``registry.PassInfo``): the config loader, the pipeline and ``overlap
presets`` read it, in this order.
"""

from . import dynamics, msd, offset, overshoot
from .registry import PassInfo

PASSES: dict[str, PassInfo] = {p.name: p for p in (offset.PASS, overshoot.PASS, msd.PASS, dynamics.PASS)}
