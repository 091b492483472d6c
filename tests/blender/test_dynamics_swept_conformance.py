"""The default collision (``swept``) against the VRMC_springBone conformance scene (issue 24 item 1): it is the
spec's update (tests/blender/test_dynamics.py's independent reference, which runs ``collision: vrm``) at every
frame until the first step the spec leaves a tail inside the hips' sphere, and from there on it plays outside it
at every frame, where the spec does not."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from mathutils import Vector  # noqa: E402
from test_dynamics import PARAMS, SPHERE, _apply, _config, _played_tails, vrm_reference  # noqa: E402


@pytest.fixture(scope="module")
def tail60(tmp_path_factory):
    return scenes.build_swing_tail(tmp_path_factory.mktemp("tail") / "tail60.blend", 60)


def _inside(path, frames, tails) -> np.ndarray:
    """How deep each frame's deepest tail of ``tails (F, N, 3)`` is inside the hips' sphere grown by the joint
    radius, as Blender places the sphere in ``path`` (negative: outside)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    hit = PARAMS["hit_radius"]
    out = []
    for f, frame in enumerate(frames):
        bpy.context.scene.frame_set(frame)
        centre = rig.matrix_world @ rig.pose.bones["body"].matrix @ Vector(SPHERE["offset"])
        out.append(max(SPHERE["radius"] + hit - (Vector(t) - centre).length for t in tails[f]))
    return np.array(out)


def test_the_default_is_the_spec_until_the_spec_leaves_a_tail_inside(tail60, tmp_path, make_config):
    out = tmp_path / "swept.blend"
    report = _apply(_config(make_config, tail60, out, step_hz=60))  # no collision given
    assert report["passes"][0]["params"]["collision"] == "swept"  # the default
    first, last = report["frame_range"]
    frames = range(first, last + 1)
    expected, deepest = vrm_reference(tail60, first, last, PARAMS, SPHERE)
    spec_inside = _inside(tail60, frames, expected)
    left = int(np.argmax(spec_inside > 1e-9))  # the first frame the spec's step ends inside
    assert deepest > 0.02 and 3 <= left < len(frames) - 10
    played = _played_tails(out, frames)
    error = np.linalg.norm(played - expected, axis=-1).max(axis=1)
    assert error[:left].max() < 1e-4, error[:left]  # the spec's tails up to there (the tail first reaches the
    # sphere at that step: a contact the spec resolves outside is kept bit for bit, test_swept_collisions.py)
    assert error[left:].max() > 1e-3  # then not: the spec's tail is inside, swept's is not
    assert _inside(tail60, frames, played).max() < 1e-5
    stats = report["passes"][0]["chains"]["tail"]
    assert stats["max_penetration_m"] < 1e-6 and stats["max_penetration_played_m"] < 1e-5
