"""No module outside ``overlap_cli/passes/`` asks for a pass by name: what the rest of the code needs to know of a
pass (does it read the world, what does it warn at this frame rate) the pass declares in its ``PassInfo``."""

from __future__ import annotations

import re
from pathlib import Path

from overlap_cli.passes import PASSES

PACKAGE = Path(__file__).resolve().parents[2] / "overlap_cli"


def comparisons(name: str) -> re.Pattern:
    """A pass name as a string literal compared with (``==``, ``!=``), tested for membership (``in``), matched
    (``case``) or looked up in the pass table (``PASSES["..."]``)."""
    quoted = rf"""["']{re.escape(name)}["']"""
    return re.compile("|".join([
        rf"(==|!=)\s*{quoted}", rf"{quoted}\s*(==|!=)",
        rf"{quoted}\s+(not\s+)?in\b", rf"\bin\s*[(\[{{][^)\]}}]*{quoted}",
        rf"\bcase\s+{quoted}", rf"PASSES\[\s*{quoted}\s*\]",
    ]))


def named_passes(source: str) -> list[str]:
    """The lines of ``source`` that ask for a pass by name."""
    patterns = [comparisons(name) for name in PASSES]
    return [line.strip() for line in source.splitlines() if any(p.search(line) for p in patterns)]


def test_the_pattern_finds_a_pass_asked_for_by_name():
    assert named_passes('if p.name == "msd" and p.params.solver == "per_frame":') != []
    assert named_passes("    if spec.name != 'dynamics':") != []
    assert named_passes('simulated = {c for p in pipeline if p.name in ("dynamics",) for c in p.chains}') != []
    assert named_passes('info = PASSES["dynamics"]') != []
    assert named_passes('f"this {spec.name} pass follows the rig": put the dynamics pass first') == []


def test_no_module_outside_passes_names_a_pass():
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        if PACKAGE / "passes" in path.parents:
            continue
        lines = named_passes(path.read_text(encoding="utf-8"))
        if lines:
            found[str(path.relative_to(PACKAGE))] = lines
    assert found == {}, "declare it in the pass's PassInfo instead (passes/registry.py)"


PARAMETER_BY_NAME = re.compile(r"""getattr\([\w.]*params,\s*["']""")


def test_no_module_outside_passes_reads_a_parameter_by_name():
    """What a parameter means to the rest of the code its declaration says (its kind, ``steers_evaluation``) or its
    pass's PassInfo (``joint_radius``), not a name looked up outside the pass."""
    assert PARAMETER_BY_NAME.search('hits = [getattr(p.params, "hit_radius", 0.0) for p in pipeline]')
    found = {str(path.relative_to(PACKAGE)): [line.strip() for line in path.read_text(encoding="utf-8").splitlines()
                                              if PARAMETER_BY_NAME.search(line)]
             for path in sorted(PACKAGE.rglob("*.py")) if PACKAGE / "passes" not in path.parents}
    assert {k: v for k, v in found.items() if v} == {}
