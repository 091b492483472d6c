"""numpy, imported when first used: ``from .lazy import np`` in a module the pass table imports. Pure (no bpy).

``overlap presets`` and ``overlap --help`` read the pass table (the pass modules, the curve model) and never compute,
so they should not pay numpy's import (~0.1 s). ``np`` here is numpy itself when numpy is already imported, and
otherwise a stand-in whose first attribute use imports numpy and then binds the real module in its place: in this
module and in every module of this package whose global ``np`` is the stand-in, so the code that computes looks its
functions up on numpy itself, at numpy's own speed, from then on. A value kept of the stand-in elsewhere still
works (it answers with numpy's attributes).

The contract for a module that imports ``np`` from here: nothing it runs at import time (module level, class bodies,
default arguments, decorators) uses ``np`` — annotations are strings there (``from __future__ import annotations``).
``tests/cli/test_startup_imports.py`` holds ``overlap presets`` to it.
"""

from __future__ import annotations

import importlib
import sys
import types


class _Deferred(types.ModuleType):
    """A module's stand-in that imports it on the first attribute not found (see the module's docstring)."""

    def __getattr__(self, name: str):
        module = importlib.import_module(self.__name__)
        self.__dict__.update(module.__dict__)
        _bind(self, module)
        return getattr(module, name)


def _bind(stand_in: _Deferred, module: types.ModuleType) -> None:
    """Put ``module`` where ``stand_in`` is this package's modules' global ``np``."""
    package = __name__.rpartition(".")[0]
    for name, importer in list(sys.modules.items()):
        if name == package or name.startswith(package + "."):
            namespace = getattr(importer, "__dict__", None)
            if namespace is not None and namespace.get("np") is stand_in:
                namespace["np"] = module


np = sys.modules.get("numpy") or _Deferred("numpy")
