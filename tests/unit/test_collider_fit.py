"""Colliders from the body, the pure side (issue 24 item 2): a capsule per bone fitted to its weighted vertices
(``collider_fit``), the config's ``group: auto`` and the YAML ``overlap colliders`` writes. No bpy: the expected
figures are computed by hand here."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from overlap_cli import collider_fit
from overlap_cli.collider_fit import Fit, clear_of, colliders_yaml, fit_capsule, free_part, selected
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


def bone_frame(head, tail, x_hint=(1.0, 0.0, 0.0)):
    """A bone's rest matrix (as ``Bone.matrix_local``) from ``head`` to ``tail``: Y along it, X the part of
    ``x_hint`` across it; and its length."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    y = (tail - head) / np.linalg.norm(tail - head)
    x = np.asarray(x_hint, float) - (np.asarray(x_hint, float) @ y) * y
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, np.cross(x, y), head
    return m, float(np.linalg.norm(tail - head))


def fit(bone, points, weights, head, tail, **kw):
    """``fit_capsule`` on the bone from ``head`` to ``tail``."""
    return fit_capsule(bone, points, weights, *bone_frame(head, tail, kw.pop("x_hint", (1.0, 0.0, 0.0))), **kw)


def test_points_on_a_cylinder_give_its_radius_along_the_bone_in_metres():
    head, tail = (0.1, -0.2, 1.0), (0.4, 0.2, 1.5)  # a slanted bone of length sqrt(0.09 + 0.16 + 0.25)
    points = cylinder(0.07, head, tail)
    got = fit("thigh.L", points, np.ones(len(points)), head, tail)
    assert got.capsule.radius == pytest.approx(0.07, abs=1e-12) and got.axis == "rest"
    assert got.capsule.offset == (0.0, 0.0, 0.0)
    assert got.capsule.tail == pytest.approx((0.0, math.sqrt(0.5), 0.0), abs=1e-12)
    assert got.points == len(points) and isinstance(got.capsule, Capsule) and got.capsule.bone == "thigh.L"
    scaled = fit("thigh.L", points, np.ones(len(points)), head, tail, metres_per_unit=0.01)  # centimetres
    assert scaled.capsule.radius == pytest.approx(0.0007) and scaled.capsule.tail[1] == pytest.approx(0.01 * math.sqrt(0.5))


def test_a_body_off_its_guessed_bone_gets_a_capsule_along_its_own_axis_in_the_bones_frame():
    # An importer's guessed tail: the bone runs 0.3 along +Y from (0.1, 0, 0) while its vertices are a cylinder of
    # radius 0.05 from (0.1, 0, 0) to (0.1, 0.2, 0.6). Fitted along the rest segment it would be a fat capsule.
    head, cyl_low, cyl_high = np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.2, 0.6])
    points = cylinder(0.05, cyl_low, cyl_high)
    weights = np.repeat([1.0, 0.9, 0.7, 0.9, 1.0], 16)  # by ring, symmetric: the weighted centroid stays mid-axis
    rest, length = bone_frame(head, head + [0.0, 0.3, 0.0], x_hint=(0.0, 0.0, 1.0))
    got = fit_capsule("spine", points, weights, rest, length, metres_per_unit=0.01)
    assert got.axis == "vertices" and got.capsule.radius == pytest.approx(0.0005, abs=1e-12)
    # the rings at the two ends are the 10th and 90th percentiles along the axis; in the bone's frame (the rest
    # matrix's transpose undoes it) and centimetres -> metres
    expected = [tuple(0.01 * (rest[:3, :3].T @ (p - head))) for p in (cyl_low, cyl_high)]
    assert got.capsule.offset == pytest.approx(expected[0], abs=1e-12)  # the end nearer the head first
    assert got.capsule.tail == pytest.approx(expected[1], abs=1e-12)
    # the same vertices round their own bone keep the rest segment, exactly
    along, length = bone_frame(cyl_low, cyl_high)
    kept = fit_capsule("spine", points, weights, along, length)
    assert kept.axis == "rest" and kept.capsule.offset == (0.0, 0.0, 0.0) and kept.capsule.tail == (0.0, length, 0.0)
    assert kept.capsule.radius == pytest.approx(0.05, abs=1e-12)


def test_the_principal_segment_is_the_weighted_principal_axis_by_another_computation():
    rng = np.random.default_rng(7)
    points = rng.normal(size=(400, 3)) * [0.3, 0.05, 0.1] @ np.linalg.qr(rng.normal(size=(3, 3)))[0] + [1, 2, 3]
    weights = rng.uniform(0.5, 1.0, 400)
    low, high = collider_fit.principal_segment(points, weights, 80.0)
    # reference: the first right singular vector of the weighted, centred points (SVD, not an eigensolver)
    centroid = (weights[:, None] * points).sum(0) / weights.sum()
    axis = np.linalg.svd(np.sqrt(weights)[:, None] * (points - centroid))[2][0]
    along = np.sort((points - centroid) @ axis)
    rank = lambda p: np.interp(p / 100 * 399, np.arange(400), along)  # noqa: E731 (numpy's linear percentile)
    ends = sorted([centroid + rank(20) * axis, centroid + rank(80) * axis], key=lambda e: (e - low) @ (e - low))
    assert ends[0] == pytest.approx(low, abs=1e-9) and ends[1] == pytest.approx(high, abs=1e-9)


def test_the_axis_replaces_the_rest_segment_only_for_a_capsule_a_tenth_smaller():
    assert collider_fit.capsule_volume(0.0, 1.0) == pytest.approx(4 / 3 * math.pi)  # a ball
    assert collider_fit.capsule_volume(2.0, 0.5) == pytest.approx(math.pi * 0.25 * 2 + 4 / 3 * math.pi * 0.125)
    # a cylinder of radius 0.05 from (0,0,0) to (0,0,1), its bone tilted by angle a about its head: along the bone
    # the radius grows, the axis fit does not change; the switch is where the volume ratio crosses AXIS_GAIN
    points = cylinder(0.05, (0, 0, 0), (0, 0, 1), rings=21)
    low, high = collider_fit.principal_segment(points, np.ones(len(points)), 90.0)  # rings 2 and 18: 0.1 to 0.9
    assert low[2] == pytest.approx(0.1) and high[2] == pytest.approx(0.9)
    axis_volume = collider_fit.capsule_volume(0.8, collider_fit.segment_radius(points, low, high, 90.0))
    switched = []
    for degrees in (0.5, 1.0, 2.0, 4.0, 8.0):
        a = math.radians(degrees)
        tilted = fit("b", points, np.ones(len(points)), (0, 0, 0), (0, math.sin(a), math.cos(a)))
        rest_radius = collider_fit.segment_radius(points, (0, 0, 0), (0, math.sin(a), math.cos(a)), 90.0)
        switch = axis_volume <= collider_fit.AXIS_GAIN * collider_fit.capsule_volume(1.0, rest_radius)
        assert tilted.axis == ("vertices" if switch else "rest"), degrees
        switched.append(switch)
    assert switched[0] is False and switched[-1] is True  # both sides of the rule are seen
    assert fit("b", points, np.ones(len(points)), (0, 0, 0), (0, math.sin(0.07), math.cos(0.07))).axis == "vertices"
    assert fit("b", points, np.ones(len(points)), (0, 0, 0), (0, math.sin(0.001), math.cos(0.001))).axis == "rest"


def test_the_radius_is_the_stated_percentile_of_the_distances_to_the_segment_caps_counted():
    # Ten points at distances 1..10 from the segment (0,0,0)-(0,1,0): on its side, or beyond its tail end (a cap).
    points = [(d, 0.5, 0.0) for d in range(1, 6)] + [(0.0, 1.0 + d, 0.0) for d in range(6, 11)]
    # rank p/100 * (n - 1) between the sorted distances, linearly: 90th -> 9 + 0.1 * (10 - 9) = 9.1; 50th -> 5.5
    radius = collider_fit.segment_radius
    assert radius(points, (0, 0, 0), (0, 1, 0), 90) == pytest.approx(9.1)
    assert radius(points, (0, 0, 0), (0, 1, 0), 50) == pytest.approx(5.5)
    assert radius(points, (0, 0, 0), (0, 1, 0), 100) == pytest.approx(10.0)
    # vertices beyond the head end are measured to the head: (0, -3, 0) is 3 away
    assert collider_fit.segment_distances([(0, -3, 0), (2, 0.25, 0)], (0, 0, 0), (0, 1, 0)) == pytest.approx([3, 2])


def test_vertices_under_the_weight_threshold_do_not_count():
    points = cylinder(0.05, (0, 0, 0), (0, 0, 1)).tolist() + [(0.5, 0.0, 0.5)] * 20  # a far patch, lightly weighted
    weights = [1.0] * 80 + [0.3] * 20
    got = fit("b", points, weights, (0, 0, 0), (0, 0, 1))
    assert got.capsule.radius == pytest.approx(0.05) and got.points == 80
    wider = fit("b", points, weights, (0, 0, 0), (0, 0, 1), min_weight=0.25)
    ends = collider_fit.segment_of(wider.capsule, bone_frame((0, 0, 0), (0, 0, 1))[0])
    assert wider.points == 100 and collider_fit.segment_distances([(0.5, 0.0, 0.5)], *ends)[0] <= wider.capsule.radius


def test_too_few_vertices_or_none_off_one_line_fit_nothing():
    few = fit("b", [(1, 0, 0)] * 3, [1.0] * 3, (0, 0, 0), (0, 1, 0))
    assert few.capsule is None and few.points == 3 and "fewer than 4" in few.why
    on = fit("b", [(0, y, 0) for y in (0.1, 0.2, 0.3, 0.4)], [1.0] * 4, (0, 0, 0), (0, 1, 0))
    assert on.capsule is None and "lie on one line (radius 0)" in on.why
    # on a line off the bone: along it from the 10th to the 90th percentile (0.05 to 0.45), the two end points
    # 0.05 beyond the ends, the 90th percentile of [0, 0, 0, 0, 0.05, 0.05] (rank 4.5) the radius
    line = fit("b", [(1, 0.1 * k, 0) for k in range(6)], [1.0] * 6, (0, 0, 0), (0, 1, 0), x_hint=(1, 0, 0))
    assert line.axis == "vertices" and line.capsule.radius == pytest.approx(0.05)
    ends = sorted([line.capsule.offset, line.capsule.tail])  # the bone's frame is the points' here (X, Y, Z)
    assert ends[0] == pytest.approx((1.0, 0.05, 0.0)) and ends[1] == pytest.approx((1.0, 0.45, 0.0))


def test_bones_are_selected_by_include_and_exclude_patterns():
    bones = ["spine", "thigh.L", "thigh.R", "shin.L", "tail.000", "DEF-hand.L"]
    assert selected(bones) == bones
    assert selected(bones, include=["thigh.*", "shin.*"]) == ["thigh.L", "thigh.R", "shin.L"]
    assert selected(bones, exclude=["tail.*", "DEF-*"]) == ["spine", "thigh.L", "thigh.R", "shin.L"]
    assert selected(bones, include=["*.L"], exclude=["shin*"]) == ["thigh.L", "DEF-hand.L"]
    assert selected(bones, include=["Thigh*"]) == []  # case-sensitive, as the chains' exclude


def test_a_capsule_reaching_a_chain_joint_at_rest_is_thinned_to_clear_it():
    fit = Fit("hips", Capsule(bone="hips", offset=(0, 0, 0), tail=(0, 0.2, 0), radius=0.1), 10)
    rest, _length = bone_frame((0.0, 0.0, 1.0), (0.0, 0.0, 1.2))
    # joints 0.06 from the side and 0.15 beyond the tail end: the nearer sets the room, less the clearance (the
    # side one blocks the whole segment: shortening cannot clear it)
    thinned = clear_of(fit, rest, np.array([[0.06, 0.0, 1.1], [0.0, 0.0, 1.35]]), clearance=0.02)
    assert thinned.capsule.radius == pytest.approx(0.04) and "thinned from 0.1 m" in thinned.why
    assert thinned.capsule.tail == fit.capsule.tail and thinned.points == 10
    assert clear_of(fit, rest, np.array([[0.15, 0.0, 1.1]]), clearance=0.02) is fit  # room enough: as fitted
    assert clear_of(fit, rest, np.zeros((0, 3))) is fit
    gone = clear_of(fit, rest, np.array([[0.01, 0.0, 1.1]]), clearance=0.02)
    assert gone.capsule is None and "on its bone" in gone.why
    # centimetre units: 6 units from the bone are 0.06 m
    cm_rest, _ = bone_frame((0.0, 0.0, 100.0), (0.0, 0.0, 120.0))
    cm = clear_of(fit, cm_rest, np.array([[6.0, 0.0, 110.0]]), clearance=0.02, metres_per_unit=0.01)
    assert cm.capsule.radius == pytest.approx(0.04)


def test_a_joint_beside_one_end_shortens_the_capsule_where_that_keeps_more_of_it():
    # A capsule (0,0,0)-(0,1,0) of radius 0.1 and a joint 0.05 off its axis at 0.9 along: thinning would leave a
    # radius 0.05 (a volume of pi*0.05^2*(1 + 4/3*0.05) = 0.0084); the joint blocks the axis within
    # sqrt(0.1^2 - 0.05^2) = 0.0866 of its foot, so [0, 0.8134] keeps the radius (pi*0.01*(0.8134 + 0.1333) = 0.0297).
    fit = Fit("hips", Capsule(bone="hips", offset=(0, 0, 0), tail=(0, 1, 0), radius=0.1), 10, axis="vertices")
    rest = np.eye(4)
    joint = np.array([[0.05, 0.9, 0.0]])
    short = clear_of(fit, rest, joint)
    expected = 0.9 - math.sqrt(0.1**2 - 0.05**2)
    assert short.capsule.radius == 0.1 and short.capsule.offset == (0.0, 0.0, 0.0)
    assert short.capsule.tail == pytest.approx((0.0, expected, 0.0), abs=1e-12) and short.axis == "vertices"
    assert "shortened from 1 m to 0.8134 m" in short.why
    # brute force: every point of the kept segment is at least the radius from the joint, and a longer one is not
    along = np.linspace(0.0, expected, 10001)[:, None] * np.array([0.0, 1.0, 0.0])
    assert np.linalg.norm(along - joint, axis=1).min() >= 0.1 - 1e-12
    assert np.linalg.norm(np.array([0.0, expected + 1e-6, 0.0]) - joint) < 0.1
    # with a clearance, in a rotated bone frame (the capsule's ends follow its bone's axes) and in centimetres
    turn = np.eye(4)
    turn[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # the bone's Y is the armature's -X
    turn[:3, 3] = (10.0, 0.0, 0.0)
    cm = clear_of(fit, turn, np.array([[10.0 - 90.0, 5.0, 0.0]]), clearance=0.02, metres_per_unit=0.01)
    assert cm.capsule.tail == pytest.approx((0.0, 0.9 - math.sqrt(0.12**2 - 0.05**2), 0.0), abs=1e-12)


def test_the_free_part_of_a_segment_is_its_longest_stretch_no_joint_blocks():
    # blocked: (0.2 +- 0.1) and (0.6 +- 0.05) on [0, 1] at reach 0.1 (the second one 0.0866 off the axis)
    low, high = free_part(1.0, np.array([0.2, 0.6]), np.array([0.0, math.sqrt(0.1**2 - 0.05**2)]), 0.1)
    assert (low, high) == pytest.approx((0.65, 1.0))
    assert free_part(1.0, np.array([0.5]), np.array([0.0]), 0.6) is None  # blocked end to end
    assert free_part(1.0, np.array([0.5]), np.array([0.2]), 0.1) == (0.0, 1.0)  # too far off the axis to block
    assert free_part(1.0, np.array([0.3, 0.35]), np.array([0.0, 0.0]), 0.1) == pytest.approx((0.45, 1.0))  # overlapping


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
            Fit("spine.003", None, 2, "2 vertices weighted 0.5 or more (fewer than 4)"),
            Fit("b_Spine01_02", Capsule(bone="b_Spine01_02", offset=(0.10213, 0.0671, -0.00604),
                                        tail=(0.13387, -0.21349, 0.0041), radius=0.111), 106, axis="vertices")]
    text = colliders_yaml("body", fits, percentile=90, min_weight=0.5, source="shot.blend, armature Rig")
    assert "# skipped: spine.003 (2 vertices" in text and "-0," not in text and "-0]" not in text  # no minus zero
    fragment = yaml.safe_load(text)
    cfg = load_config(make_config(HEAD.replace(", legs", "").replace("colliders:\n", "") + text))  # pasted
    loaded = cfg.colliders["body"]
    assert [c.bone for c in loaded] == ["thigh.L", "no", 'odd "name"', "b_Spine01_02"] == [c["bone"] for c in fragment["colliders"]["body"]]
    assert loaded[0] == Capsule(bone="thigh.L", offset=(0.0, 0.0, 0.0), tail=(0.0, 0.4123, 0.0), radius=0.0712)
    assert loaded[1].offset == (0.0, 0.0, 0.0) and loaded[2].tail == (0.0, 0.0, 0.0) and loaded[2].radius == 1.5
    # a capsule along its vertices' axis: both ends in the bone's frame, as a hand-written capsule gives them
    assert loaded[3] == Capsule(bone="b_Spine01_02", offset=(0.1021, 0.0671, -0.006), tail=(0.1339, -0.2135, 0.0041),
                                radius=0.111)
    assert "106 vertices, vertices' axis" in text and "120 vertices, rest segment" in text


def test_the_fitting_imports_without_bpy():
    import subprocess
    import sys

    from helpers import BLOCK_BPY

    code = BLOCK_BPY + "import overlap_cli.collider_fit\nassert 'bpy' not in sys.modules\nprint('ok')\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
