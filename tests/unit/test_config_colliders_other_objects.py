"""Issue 24 item 3, the config side: a collider entry may move with a bone of another armature (``armature`` and
``bone``) or with an object (``object``); what it names is checked against the file when a pass runs
(tests/blender/test_colliders_other_objects.py). Pure (no bpy)."""

from __future__ import annotations

import pytest

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError
from overlap_cli.model import Bounds, Capsule, Sphere, bounds_shape

HEAD = """\
version: 1
input: shot.blend
chains:
  tail: [tail.000, tail.001]
pipeline:
  - {pass: dynamics, colliders: [c]}
colliders:
  c:
"""


def colliders_of(make_config, entries: str):
    return load_config(make_config(HEAD + entries)).colliders["c"]


def error_of(make_config, entries: str) -> str:
    with pytest.raises(ConfigError) as info:
        colliders_of(make_config, entries)
    text = str(info.value)
    assert "\n" not in text
    return text


def test_entries_on_other_objects(make_config):
    own, other, empty = colliders_of(make_config, "    - {bone: hips, radius: 0.1}\n"
                                                  "    - {armature: Other, bone: arm, tail: [0, 0.4, 0], radius: 0.05}\n"
                                                  "    - {object: Ball, offset: [0, 0, 0.1], radius: 0.2}\n")
    assert own == Sphere(bone="hips", radius=0.1) and own.source == "hips"
    assert other == Capsule(bone="arm", armature="Other", tail=(0.0, 0.4, 0.0), radius=0.05)
    assert other.source == ("Other", "arm")
    assert empty == Sphere(object="Ball", offset=(0.0, 0.0, 0.1), radius=0.2) and empty.source == ("Ball", None)
    assert empty.where.endswith("colliders.c[2]")
    # the report (and the config digest) list the new keys only where given: a plain entry lists as before
    assert own.as_dict() == {"bone": "hips", "offset": [0.0, 0.0, 0.0], "radius": 0.1, "tail": None, "normal": None}
    assert other.as_dict()["armature"] == "Other" and "object" not in other.as_dict()
    assert empty.as_dict()["object"] == "Ball" and empty.as_dict()["bone"] is None


@pytest.mark.parametrize("entry, message", [
    ("{object: Ball, bone: arm, radius: 0.1}", "colliders.c[0].bone: an 'object' collider moves with the object"),
    ("{object: Ball, armature: Other, radius: 0.1}", "colliders.c[0].armature: an 'object' collider moves with"),
    ("{armature: Other, radius: 0.1}", "colliders.c[0]: missing 'bone': the bone the shape moves with (on that"),
    ("{radius: 0.1}", "colliders.c[0]: missing 'bone': the bone the shape moves with (or 'object'"),
    ("{object: 3, radius: 0.1}", "colliders.c[0].object: expected a non-empty string, got"),
    ("{armature: '', bone: arm, radius: 0.1}", "colliders.c[0].armature: expected a non-empty string"),
    ("{objekt: Ball, radius: 0.1}", "colliders.c[0]"),
    ("{where: here, bone: arm, radius: 0.1}", "colliders.c[0]"),
])
def test_entry_errors_name_the_yaml_path(make_config, entry, message):
    assert message in error_of(make_config, f"    - {entry}\n")


def test_an_object_entry_with_no_shape_collides_by_its_bounds(make_config):
    (rock,) = colliders_of(make_config, "    - {object: Rock}\n")
    assert rock == Bounds(object="Rock") and rock.source == ("Rock", None)
    assert rock.as_dict() == {"bone": None, "offset": None, "radius": 0.0, "tail": None, "normal": None,
                              "object": "Rock"}
    assert "colliders.c[0]: missing 'radius' (m)" in error_of(make_config, "    - {object: Rock, offset: [0, 0, 0]}\n")


def test_bounds_shape():
    # a 0.2 x 0.2 x 1 box standing on z = 0, in centimetres: the capsule of a 10 cm radius a radius in from its ends
    capsule = bounds_shape("Post", (-10.0, -10.0, 0.0), (10.0, 10.0, 100.0), 0.01)
    assert isinstance(capsule, Capsule) and capsule.object == "Post"
    assert capsule.radius == pytest.approx(0.1)
    assert capsule.offset == pytest.approx((0.0, 0.0, 0.1)) and capsule.tail == pytest.approx((0.0, 0.0, 0.9))
    # its farthest reach along the axis is the box's faces; across, the box's sides
    assert capsule.offset[2] - capsule.radius == pytest.approx(0.0) and capsule.tail[2] + capsule.radius == pytest.approx(1.0)
    # a flat board lies along its longest side, its radius half the next
    board = bounds_shape("Board", (0.0, -0.5, -0.05), (2.0, 0.5, 0.05), 1.0)
    assert board.radius == pytest.approx(0.5) and board.offset == pytest.approx((0.5, 0.0, 0.0))
    assert board.tail == pytest.approx((1.5, 0.0, 0.0))
    # a cube: a ball of half its side about its centre
    ball = bounds_shape("Die", (1.0, 1.0, 1.0), (3.0, 3.0, 3.0), 1.0)
    assert isinstance(ball, Sphere) and ball.radius == pytest.approx(1.0) and ball.offset == pytest.approx((2, 2, 2))
