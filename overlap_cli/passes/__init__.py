"""The passes: pure functions ``(curves, params, ...) -> (new curves, stats)``, one module each.

No pass imports bpy or mutates its input curves. ``PASSES`` is the one table of
them (``registry.PassInfo``), found, not listed: every module of this package that
declares ``PASS = PassInfo(...)`` is a pass. The config loader, the pipeline,
``overlap presets``, the panel and the report schema read it in ``PassInfo.order``
(ascending); the report schema also reads each pass module's ``CHAIN_STATS`` (``CHAIN_STATS``
here, by pass name). A new pass takes the next free order: the panel stores its pass choice
by position, so a pass placed between others would change what saved files show.
"""

from __future__ import annotations

import importlib
import pkgutil

from .registry import PassInfo


def _pass_modules() -> list:
    """The modules of this package that declare a ``PASS``, in their passes' order."""
    found = []
    for entry in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{entry.name}")
        if isinstance(getattr(module, "PASS", None), PassInfo):
            found.append(module)
    for key in ("name", "order"):
        values = [getattr(m.PASS, key) for m in found]
        if len(set(values)) < len(values) or min(m.PASS.order for m in found) <= 0:
            raise ImportError(f"each pass needs its own name and order > 0: "
                              f"{ {m.__name__: (m.PASS.name, m.PASS.order) for m in found} }")
    return sorted(found, key=lambda m: m.PASS.order)


_MODULES = _pass_modules()
PASSES: dict[str, PassInfo] = {m.PASS.name: m.PASS for m in _MODULES}
CHAIN_STATS: dict[str, dict] = {m.PASS.name: m.CHAIN_STATS for m in _MODULES}
"""Per pass: the JSON Schema (``properties``, ``required``) of the statistics its ``run`` returns for each chain,
beyond the ``keys_before``, ``keys_after`` and ``bones`` the pipeline adds (``schemas``: ``<pass>Chain``)."""
