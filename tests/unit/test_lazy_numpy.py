"""overlap_cli.lazy: ``np`` imports numpy on its first attribute use, then is numpy itself in every module of the
package that holds it; nothing the pass table imports uses numpy at import time. Each check runs in a fresh
interpreter (this one has numpy already)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def run(code: str) -> str:
    """Run ``code`` in a fresh interpreter with this checkout first on the path; its stdout (it must exit 0)."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                            timeout=120, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_the_pass_table_imports_without_numpy_and_numpy_comes_on_first_use():
    out = run("""
        import sys
        import overlap_cli.passes, overlap_cli.config, overlap_cli.lazy as lazy
        from overlap_cli import curves, rotations
        from overlap_cli.passes import dynamics, sparse
        print("numpy" in sys.modules, type(lazy.np).__name__, rotations.np is lazy.np)
        kept = lazy.np  # a stand-in kept elsewhere than a module's global np
        print(len(curves.KEY_FIELDS), list(curves.KEY_FIELDS)[:2], "numpy" in sys.modules)
        q = rotations.swing([0.0, 1.0, 0.0], [[1.0, 0.0, 0.0]])  # numpy through the stand-in
        import numpy
        print(type(q).__name__, numpy.allclose(q, [[0.5 ** 0.5, 0.0, 0.0, -(0.5 ** 0.5)]]))
        print(all(m.np is numpy for m in (rotations, curves, dynamics, sparse, lazy)))
        print(kept.zeros is numpy.zeros, kept.linalg is numpy.linalg, curves.KEY_FIELDS["co"] == (2, numpy.float64))
        from overlap_cli import metrics  # imported after: gets numpy itself
        print(metrics.np is numpy)
    """).split("\n")
    assert out[0] == "False _Deferred True"
    assert out[1] == "14 ['co', 'handle_left'] False"
    assert out[2] == "ndarray True"
    assert out[3:6] == ["True", "True True True", "True"]


def test_np_is_numpy_when_numpy_came_first():
    assert run("import numpy, overlap_cli.lazy as lazy, overlap_cli.curves as c; print(lazy.np is numpy, "
               "c.np is numpy)").strip() == "True True"


def test_a_stand_in_outside_the_package_is_left_as_it_is_and_still_works():
    out = run("""
        from overlap_cli.lazy import np as kept
        import types, sys
        outside = types.ModuleType("elsewhere")
        outside.np = kept
        sys.modules["elsewhere"] = outside
        print(float(kept.sqrt(4.0)), outside.np is kept, outside.np.pi == __import__("numpy").pi)
    """)
    assert out.strip() == "2.0 True True"


def test_a_missing_attribute_is_an_attribute_error():
    out = run("""
        from overlap_cli.lazy import np
        try:
            np.no_such_function
        except AttributeError as exc:
            print("AttributeError", "no_such_function" in str(exc))
    """)
    assert out.strip() == "AttributeError True"
