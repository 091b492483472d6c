"""Colliders from the body, the pure side (issue 24 item 2): a capsule per bone fitted to its weighted vertices
(``collider_fit``), the config's ``group: auto`` and the YAML ``overlap colliders`` writes. No bpy: the expected
figures are computed by hand here."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from overlap_cli import collider_fit
from overlap_cli.collider_fit import Fit, clear_of, colliders_yaml, fit_capsule, selected
from overlap_cli.config import AutoColliders, load_config
from overlap_cli.errors import ConfigError
from overlap_cli.model import Capsule


def cylinder(radius, head, tail, rings=5, around=16):
    """Points on the side of the cylinder of ``radius`` round the segment ``head`` - ``tail`` (rings from end to
    end), built from an orthonormal frame of the segment."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    axis = (tail - head) / np.linalg.norm(tail - head)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    out = []
    for s in np.linspace(0.0, 1.0, rings):
        for k in range(around):
            a = 2 * math.pi * k / around
            out.append(head + s * (tail - head) + radius * (math.cos(a) * u + math.sin(a) * v))
    return np.array(out)


def test_points_on_a_cylinder_give_its_radius_along_the_bone_in_metres():
    head, tail = (0.1, -0.2, 1.0), (0.4, 0.2, 1.5)  # a slanted bone of length sqrt(0.09 + 0.16 + 0.25)
    points = cylinder(0.07, head, tail)
    fit = fit_capsule("thigh.L", points, np.ones(len(points)), head, tail)
    assert fit.capsule.radius == pytest.approx(0.07, abs=1e-12)
    assert fit.capsule.offset == (0.0, 0.0, 0.0)
    assert fit.capsule.tail == pytest.approx((0.0, math.sqrt(0.5), 0.0), abs=1e-12)
    assert fit.points == len(points) and isinstance(fit.capsule, Capsule) and fit.capsule.bone == "thigh.L"
    scaled = fit_capsule("thigh.L", points, np.ones(len(points)), head, tail, metres_per_unit=0.01)  # centimetres
    assert scaled.capsule.radius == pytest.approx(0.0007) and scaled.capsule.tail[1] == pytest.approx(0.01 * math.sqrt(0.5))


def test_the_radius_is_the_stated_percentile_of_the_distances_caps_counted():
    # Ten points at distances 1..10 from the segment (0,0,0)-(0,1,0): on its side, or beyond its tail end (a cap).
    points = [(d, 0.5, 0.0) for d in range(1, 6)] + [(0.0, 1.0 + d, 0.0) for d in range(6, 11)]
    w = np.ones(10)
    # rank p/100 * (n - 1) between the sorted distances, linearly: 90th -> 9 + 0.1 * (10 - 9) = 9.1; 50th -> 5.5
    assert fit_capsule("b", points, w, (0, 0, 0), (0, 1, 0)).capsule.radius == pytest.approx(9.1)
    assert fit_capsule("b", points, w, (0, 0, 0), (0, 1, 0), percentile=50).capsule.radius == pytest.approx(5.5)
    assert fit_capsule("b", points, w, (0, 0, 0), (0, 1, 0), percentile=100).capsule.radius == pytest.approx(10.0)
    # vertices beyond the head end are measured to the head: (0, -3, 0) is 3 away
    assert collider_fit.segment_distances([(0, -3, 0), (2, 0.25, 0)], (0, 0, 0), (0, 1, 0)) == pytest.approx([3, 2])


def test_vertices_under_the_weight_threshold_do_not_count():
    points = cylinder(0.05, (0, 0, 0), (0, 0, 1)).tolist() + [(0.5, 0.0, 0.5)] * 20  # a far patch, lightly weighted
    weights = [1.0] * 80 + [0.3] * 20
    fit = fit_capsule("b", points, weights, (0, 0, 0), (0, 0, 1))
    assert fit.capsule.radius == pytest.approx(0.05) and fit.points == 80
    assert fit_capsule("b", points, weights, (0, 0, 0), (0, 0, 1), min_weight=0.25).capsule.radius == pytest.approx(0.5)


def test_too_few_vertices_or_none_off_the_bone_fit_nothing():
    few = fit_capsule("b", [(1, 0, 0)] * 3, [1.0] * 3, (0, 0, 0), (0, 1, 0))
    assert few.capsule is None and few.points == 3 and "fewer than 4" in few.why
    on = fit_capsule("b", [(0, y, 0) for y in (0.1, 0.2, 0.3, 0.4)], [1.0] * 4, (0, 0, 0), (0, 1, 0))
    assert on.capsule is None and "radius 0" in on.why


def test_bones_are_selected_by_include_and_exclude_patterns():
    bones = ["spine", "thigh.L", "thigh.R", "shin.L", "tail.000", "DEF-hand.L"]
    assert selected(bones) == bones
    assert selected(bones, include=["thigh.*", "shin.*"]) == ["thigh.L", "thigh.R", "shin.L"]
    assert selected(bones, exclude=["tail.*", "DEF-*"]) == ["spine", "thigh.L", "thigh.R", "shin.L"]
    assert selected(bones, include=["*.L"], exclude=["shin*"]) == ["thigh.L", "DEF-hand.L"]
    assert selected(bones, include=["Thigh*"]) == []  # case-sensitive, as the chains' exclude


def test_a_capsule_reaching_a_chain_joint_at_rest_is_thinned_to_clear_it():
    fit = Fit("hips", Capsule(bone="hips", offset=(0, 0, 0), tail=(0, 0.2, 0), radius=0.1), 10)
    head, tail = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.2])
    # joints 0.06 from the side and 0.15 beyond the tail end: the nearer sets the room, less the clearance
    thinned = clear_of(fit, head, tail, np.array([[0.06, 0.0, 1.1], [0.0, 0.0, 1.35]]), clearance=0.02)
    assert thinned.capsule.radius == pytest.approx(0.04) and "thinned from 0.1 m" in thinned.why
    assert thinned.capsule.tail == fit.capsule.tail and thinned.points == 10
    assert clear_of(fit, head, tail, np.array([[0.15, 0.0, 1.1]]), clearance=0.02) is fit  # room enough: as fitted
    assert clear_of(fit, head, tail, np.zeros((0, 3))) is fit
    gone = clear_of(fit, head, tail, np.array([[0.01, 0.0, 1.1]]), clearance=0.02)
    assert gone.capsule is None and "on its bone" in gone.why
    # centimetre units: 6 units from the bone are 0.06 m
    cm = clear_of(fit, head * 100, tail * 100, np.array([[6.0, 0.0, 110.0]]), clearance=0.02, metres_per_unit=0.01)
    assert cm.capsule.radius == pytest.approx(0.04)


HEAD = """\
version: 1
input: shot.blend
chains:
  tail: [tail.000, tail.001]
pipeline:
  - {pass: dynamics, colliders: [body, legs]}
colliders:
"""


def test_auto_groups_in_the_config(make_config):
    cfg = load_config(make_config(HEAD + "  body: auto\n  legs: {auto: true, include: ['thigh.*', shin.L], "
                                  "exclude: '*.R', percentile: 75, min_weight: 0.3}\n"))
    assert cfg.colliders["body"] == AutoColliders(where=cfg.colliders["body"].where)
    legs = cfg.colliders["legs"]
    assert (legs.include, legs.exclude, legs.percentile, legs.min_weight) == (("thigh.*", "shin.L"), ("*.R",), 75.0, 0.3)
    assert cfg.to_dict()["colliders"]["body"] == {"auto": True, "include": ["*"], "exclude": [], "percentile": 90.0,
                                                 "min_weight": 0.5}
    # the defaults are collider_fit's
    assert (AutoColliders().percentile, AutoColliders().min_weight) == (collider_fit.DEFAULT_PERCENTILE,
                                                                     collider_fit.DEFAULT_MIN_WEIGHT)
    other = load_config(make_config(HEAD + "  body: auto\n  legs: {auto: true, percentile: 80}\n", name="b.yaml"))
    assert other.digest() != cfg.digest()


@pytest.mark.parametrize("group, message", [
    ("{auto: false}", "legs.auto: a mapping of a collider group fits it from the body: give 'auto: true'"),
    ("{include: [a]}", "legs.auto: a mapping"),
    ("{auto: true, percentile: 0}", "legs.percentile: must be above 0 and at most 100 (a percentile) (got 0)"),
    ("{auto: true, percentile: 101}", "legs.percentile: must be above 0 and at most 100"),
    ("{auto: true, min_weight: 1.5}", "legs.min_weight: must be above 0 and at most 1"),
    ("{auto: true, radius: 1}", "legs.radius: unknown key 'radius'"),
    ("{auto: true, include: []}", "legs.include: expected a non-empty list of names"),
    ("automatic", "colliders.legs: expected a non-empty list of collider shapes, or auto, got str 'automatic'"),
])
def test_bad_auto_groups_are_one_line_config_errors(make_config, group, message):
    with pytest.raises(ConfigError) as info:
        load_config(make_config(HEAD + f"  body: auto\n  legs: {group}\n"))
    assert message in str(info.value) and "\n" not in str(info.value)
    assert str(info.value).startswith(str(make_config(HEAD)) + ":")


def test_the_written_yaml_loads_back_as_the_fitted_capsules(make_config):
    fits = [Fit("thigh.L", Capsule(bone="thigh.L", offset=(0.0, 0.0, 0.0), tail=(0.0, 0.41234567, 0.0),
                                   radius=0.0712345), 120),
            Fit("no", Capsule(bone="no", offset=(0.0, -0.0, 0.0), tail=(0.0, 0.3, 0.0), radius=0.05), 40),
            Fit('odd "name"', Capsule(bone='odd "name"', offset=(0, 0, 0), tail=(0, 1e-5, 0), radius=1.5), 9),
            Fit("spine.003", None, 2, "2 vertices weighted 0.5 or more (fewer than 4)")]
    text = colliders_yaml("body", fits, percentile=90, min_weight=0.5, source="shot.blend, armature Rig")
    assert "# skipped: spine.003 (2 vertices" in text and "-0" not in text
    fragment = yaml.safe_load(text)
    cfg = load_config(make_config(HEAD.replace(", legs", "").replace("colliders:\n", "") + text))  # pasted
    loaded = cfg.colliders["body"]
    assert [c.bone for c in loaded] == ["thigh.L", "no", 'odd "name"'] == [c["bone"] for c in fragment["colliders"]["body"]]
    assert loaded[0] == Capsule(bone="thigh.L", offset=(0.0, 0.0, 0.0), tail=(0.0, 0.4123, 0.0), radius=0.0712)
    assert loaded[1].offset == (0.0, 0.0, 0.0) and loaded[2].tail == (0.0, 0.0, 0.0) and loaded[2].radius == 1.5


def test_the_fitting_imports_without_bpy():
    import subprocess
    import sys

    from helpers import BLOCK_BPY

    code = BLOCK_BPY + "import overlap_cli.collider_fit\nassert 'bpy' not in sys.modules\nprint('ok')\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
