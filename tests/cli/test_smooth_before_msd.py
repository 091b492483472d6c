"""``pass: smooth`` before the spring on the bundled mocap example, through ``overlap apply`` and real bpy."""

from __future__ import annotations

import json
import shutil

import numpy as np
import yaml
from helpers import file_curves, run_overlap

from overlap_cli.errors import EXIT_OK
from overlap_cli.passes.smooth import smooth

ARM = ["LeftShoulder", "LeftElbow", "LeftWrist", "lhand"]


def _apply(tmp_path, shot, name, pipeline):
    config = tmp_path / f"{name}.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "input": str(shot), "output": str(tmp_path / f"{name}.blend"),
        "report": str(tmp_path / f"{name}.json"), "armature": "Mocap", "action": "Hop",
        "chains": {"arm_L": ARM}, "pipeline": pipeline}))
    result = run_overlap("apply", config)
    assert result.returncode == EXIT_OK, result.stderr
    curves = {key[1:]: keys for key, keys in file_curves(tmp_path / f"{name}.blend").items()
              if key[0] == "Hop" and any(f'"{bone}"' in key[1] for bone in ARM)}
    return json.loads((tmp_path / f"{name}.json").read_text()), curves


def _rows(curves, start, end):
    """The channels' key values (channels, frames), checking that each has one key per frame of the range."""
    for keys in curves.values():
        assert np.array_equal(keys["co"][:, 0], np.arange(start, end + 1))
    return np.array([keys["co"][:, 1] for keys in curves.values()])


def test_smooth_before_msd_takes_out_jitter_without_delaying_the_motion(tmp_path, mocap_blend):
    shot = tmp_path / "mocap.blend"
    shutil.copy(mocap_blend, shot)
    spring = {"pass": "msd", "preset": "tail", "solver": "time"}
    report, both = _apply(tmp_path, shot, "both", [{"pass": "smooth", "preset": "mocap"}, spring])
    _, alone = _apply(tmp_path, shot, "smooth", [{"pass": "smooth", "preset": "mocap"}])
    _, spring_only = _apply(tmp_path, shot, "msd", [spring])

    first, second = report["passes"]
    assert (first["pass"], first["preset"], first["params"]) == ("smooth", "mocap", {"width": 2.0})
    stats = first["chains"]["arm_L"]
    assert stats["frames"] == second["chains"]["arm_L"]["frames"] and stats["cyclic"] is False
    assert stats["max_change"] > 0.0 and stats["keys_after"] == stats["keys_before"]  # mocap: a key per frame
    start, end = stats["frames"]

    # read back: the smoothed file holds the filter of the input's keys (the mocap keys every whole frame, so
    # its keys are what the pass sampled), to float32
    raw = {key[1:]: keys for key, keys in file_curves(shot).items() if key[0] == "Hop" and key[1:] in alone}
    assert len(raw) == 12 == len(alone)  # 4 bones x 3 Euler channels
    raw_rows, smoothed_rows = _rows(raw, start, end), _rows(alone, start, end)
    assert np.allclose(smoothed_rows, smooth(np.unwrap(raw_rows, axis=1), 2.0), atol=1e-5)
    # less frame-to-frame acceleration (the clip is clean capture: 2 frames at 120 fps take off about a fifth)
    assert np.abs(np.diff(smoothed_rows, 2)).mean() < 0.9 * np.abs(np.diff(raw_rows, 2)).mean()

    # zero phase: the spring after smoothing lines up with the spring alone at lag 0, not a frame later or earlier
    a, b = (rows - rows.mean(axis=1, keepdims=True) for rows in (_rows(both, start, end), _rows(spring_only, start, end)))
    assert not np.allclose(a, b)
    lags = range(-3, 4)
    score = [np.sum(a[:, 3 + k:a.shape[1] - 3 + k] * b[:, 3:b.shape[1] - 3]) for k in lags]
    assert list(lags)[int(np.argmax(score))] == 0
