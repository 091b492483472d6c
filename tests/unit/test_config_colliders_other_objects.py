"""Issue 24 item 3, the config side: a collider entry may move with a bone of another armature (``armature`` and
``bone``) or with an object (``object``); what it names is checked against the file when a pass runs
(tests/blender/test_colliders_other_objects.py). Pure (no bpy)."""

from __future__ import annotations

import pytest

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError
from overlap_cli.model import Capsule, Sphere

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
