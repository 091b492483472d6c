"""Issue 21, case 6 (keys side): a key or handle Blender stores as infinite (+-FLT_MAX, 3.4028235e38: what an
infinite value typed into Blender becomes) is refused like NaN and inf, and nothing a pass computes is written
unless Blender can store it as a finite number (float32).

Before: msd on a channel with one key at FLT_MAX wrote 71 non-finite keys and exited 0.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
from helpers import chain5_config, file_curves  # noqa: E402

from overlap_cli import engine  # noqa: E402
from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.errors import InputError  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

FLT_MAX = float(np.finfo(np.float32).max)
BONE = "chain.002"


def _edit(path, change) -> None:
    """Open ``path``, call ``change(keyframe_points)`` on HeadTurn's chain.002 rotation_euler[0], save."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    slot = action.slots[0] if compat.LAYERED else None
    fc = next(f for f in compat.action_fcurves(action, slot) if f'"{BONE}"' in f.data_path and f.array_index == 0)
    change(fc.keyframe_points)
    bpy.ops.wm.save_mainfile(filepath=str(path))


def _apply(tmp_path, make_config, blend, pipeline):
    out = tmp_path / "out.blend"
    cfg = load_config(make_config(chain5_config(input=str(blend), output=str(out), report=str(tmp_path / "r.json"),
                                                pipeline=pipeline)))
    return out, lambda: apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


MSD = [{"pass": "msd", "preset": "hair"}]


@pytest.mark.parametrize("value", [FLT_MAX, -FLT_MAX, np.inf])
def test_a_key_blender_stores_as_infinite_is_refused(chain5_blend, tmp_path, make_config, value):
    blend = shutil.copy(chain5_blend, tmp_path / "shot.blend")

    def infinite_key(points):
        points[1].co[1] = value  # frame 24
        assert abs(points[1].co[1]) >= 3.4e38
    _edit(blend, infinite_key)
    out, run = _apply(tmp_path, make_config, blend, MSD)
    with pytest.raises(InputError, match=r"bone 'chain.002'.* NaN or infinite keys \(at frames 24\)"):
        run()
    assert not out.exists()


@pytest.mark.parametrize("side", ["handle_left", "handle_right"])
def test_a_handle_blender_stores_as_infinite_is_refused(chain5_blend, tmp_path, make_config, side):
    blend = shutil.copy(chain5_blend, tmp_path / "shot.blend")

    def infinite_handle(points):
        point = points[2]  # frame 48
        point.handle_left_type = point.handle_right_type = "FREE"
        getattr(point, side)[1] = -FLT_MAX
    _edit(blend, infinite_handle)
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)  # as stored: Blender keeps the handle there
    out, run = _apply(tmp_path, make_config, blend, MSD)
    with pytest.raises(InputError, match=r"bone 'chain.002'.* NaN or infinite handles \(of the keys at frames 48\)"):
        run()
    assert not out.exists()


def test_a_result_beyond_what_blender_can_store_is_never_written(chain5_blend, tmp_path, make_config):
    """Keys near FLT_MAX are finite (and accepted), but an overshoot takes the result past it, finite in float64:
    float32 would store infinity. That is an error, and nothing is written (before the fix: 6 infinite keys
    written, exit 0)."""
    blend = shutil.copy(chain5_blend, tmp_path / "shot.blend")

    def huge(points):
        for i, point in enumerate(points):
            point.co[1] = (1.0 if i % 2 else -1.0) * 3.0e38
            point.handle_left[1] = point.handle_right[1] = point.co[1]
    _edit(blend, huge)
    assert all(np.isfinite(v["co"]).all() for v in file_curves(blend).values())
    out, run = _apply(tmp_path, make_config, blend, [{"pass": "overshoot", "strength": 0.5}])
    # the pass's own guard (pipeline) or the last one before write-back (engine.check_written): either says why
    with pytest.raises(InputError, match=r"bone 'chain.002' a value (Blender cannot store as a finite number|that is "
                                         r"not finite or beyond a key's float32)"):
        run()
    assert not out.exists()


@pytest.mark.parametrize("value", [np.nan, np.inf, 1.0e39, -FLT_MAX])
def test_the_last_guard_before_write_back_refuses_what_blender_cannot_store(value):
    """Whatever a pass (or a later change to one) lets through, the engine refuses to write it."""
    from overlap_cli.curves import Curve, new_keys

    keys = new_keys(np.array([1.0, 10.0, 20.0]), np.array([0.0, value, 0.0]))
    curve = Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys, recalc_handles=True)
    fine = Curve('pose.bones["b"].rotation_euler', 1, "b", "rotation_euler",
                 new_keys(np.array([1.0, 2.0]), np.array([0.0, 3.3e38])), recalc_handles=True)
    state = {"a": curve, "b": fine}
    where = "shot.yaml action 'Act'"
    engine.check_written(state, ["b"], where)  # below FLT_MAX: stored as it is
    with pytest.raises(InputError, match=r"channel a of bone 'b' a value Blender cannot store as a finite number "
                                         r"\(co of the keys at frames 10;"):
        engine.check_written(state, ["a", "b"], where)
