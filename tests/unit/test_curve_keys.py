"""The curve model's small rules: a split key's handles, Bezier evaluation near a flat spot of x(u), the order of
keys on the same frame, and bone names that need escaping in a data path."""

from __future__ import annotations

import numpy as np
import pytest

from overlap_cli.curves import (
    HANDLE_ALIGNED,
    HANDLE_AUTO_CLAMPED,
    bezier_at,
    concat_keys,
    new_keys,
    parse_bone_path,
    split_segment,
)
from overlap_cli.model import bone_data_path


def test_a_split_key_gets_aligned_handles_on_the_curve_it_cuts():
    """de Casteljau's new point and its two handles are collinear; ALIGNED keeps them so. The key it copies its
    other attributes from is auto-clamped, which Blender would recompute (and so change the shape)."""
    keys = new_keys([0.0, 12.0], [0.0, 1.0])
    keys["handle_left"] = np.array([[-4.0, 0.0], [8.0, 1.5]])
    keys["handle_right"] = np.array([[4.0, -0.5], [16.0, 1.0]])
    split = split_segment(keys, 0, 5.0)
    assert split["co"][1, 0] == 5.0
    assert split["handle_left_type"][1] == HANDLE_ALIGNED and split["handle_right_type"][1] == HANDLE_ALIGNED
    assert list(split["handle_left_type"][[0, 2]]) == [HANDLE_AUTO_CLAMPED] * 2  # the neighbours keep theirs
    left, point, right = split["handle_left"][1], split["co"][1], split["handle_right"][1]
    a, b = left - point, right - point
    assert abs(a[0] * b[1] - a[1] * b[0]) < 1e-12 and a @ b < 0  # on one line, on either side


# x(u) = 4u^3 - 6u^2 + 3u = 0.5 + 4 (u - 1/2)^3: monotonic, with x'(1/2) = 0 (each handle reaches the other key)
FLAT_X = np.array([0.0, 1.0, 0.0, 1.0])
FLAT_Y = np.array([0.0, -4.0, 3.5, 1.0])


@pytest.mark.parametrize("frame", [0.5 - 2.2e-7, 0.5 + 2.2e-7, 0.5 - 1e-5, 0.2, 0.9])
def test_newton_steps_stay_inside_the_bisection_bracket_where_x_is_flat(frame):
    """Solved by hand: u = 1/2 + cbrt((frame - 1/2) / 4). A Newton step where x' is nearly 0 jumps far; kept inside
    the bracket the halvings left, the few steps still land on u."""
    u = 0.5 + np.cbrt((frame - 0.5) / 4.0)
    expected = (1 - u) ** 3 * FLAT_Y[0] + 3 * (1 - u) ** 2 * u * FLAT_Y[1] + 3 * (1 - u) * u**2 * FLAT_Y[2] + u**3 * FLAT_Y[3]
    y, _ = bezier_at(FLAT_X, FLAT_Y, np.float64(frame), iterations=8, newton=3)
    assert abs(float(y) - expected) < 1e-6


def test_keys_on_the_same_frame_keep_their_order():
    """concat_keys sorts by frame, stably: of keys on one frame, the earlier part's come first, each in its order
    (enough keys that an unstable sort would reorder them)."""
    first = new_keys(np.r_[np.zeros(20), [3.0]], np.arange(21.0))
    second = new_keys(np.r_[[1.0], np.zeros(20)], 100.0 + np.arange(21.0))
    joined = concat_keys([first, second])
    assert list(joined["co"][:, 0]) == [0.0] * 40 + [1.0, 3.0]
    assert list(joined["co"][:40, 1]) == list(np.arange(20.0)) + list(100.0 + np.arange(1.0, 21.0))


@pytest.mark.parametrize("name, path", [
    ('a"b', r'pose.bones["a\"b"].location'),
    ("a\\b", r'pose.bones["a\\b"].location'),
    ('end\\', r'pose.bones["end\\"].location'),
    ('q\\"x"', r'pose.bones["q\\\"x\""].location'),
    ("plain.001", 'pose.bones["plain.001"].location'),
])
def test_bone_names_with_quotes_and_backslashes_are_escaped_as_blender_does(name, path):
    """Blender escapes a backslash as \\\\ and a quote as \\" inside the brackets (bpy.utils.escape_identifier)."""
    assert bone_data_path(name, "location") == path
    assert parse_bone_path(path) == (name, "location")


def test_a_quote_left_unescaped_is_not_a_bone_path():
    assert parse_bone_path('pose.bones["a"b"].location') is None
