"""What a config's digest is of (what it does, not where its files are), and the shortest frame range."""

from __future__ import annotations

from pathlib import Path

import pytest

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError

CONFIG = """\
version: 1
input: {input}
output: {output}
report: {report}
presets: [my_presets]
armature: Rig
frame_range: [1, 48]
reference: {{action: Hand, file: reference.blend}}
chains:
  tail: [tail.000, tail.001]
pipeline:
  - {{pass: msd, preset: mine}}
"""


def write_shot(folder: Path, k: float = 0.3, **paths) -> Path:
    """A config in ``folder`` with its own presets folder (preset msd/mine) and reference file beside it."""
    (folder / "my_presets" / "msd").mkdir(parents=True)
    (folder / "my_presets" / "msd" / "mine.yaml").write_text(f"params: {{k: {k}, m: 1.0, d: 0.3}}\n")
    (folder / "reference.blend").write_bytes(b"")
    names = {"input": "shot.blend", "output": "out.blend", "report": "out.json", **paths}
    path = folder / "shot.yaml"
    path.write_text(CONFIG.format(**names))
    return path


def test_the_same_config_elsewhere_with_other_file_names_has_the_same_digest(tmp_path):
    """Where the config, its input, output, report, presets folder and reference file are is not what it does."""
    here = load_config(write_shot(tmp_path / "a"))
    there = load_config(write_shot(tmp_path / "deep" / "b", input="../other.blend", output="x/y.blend",
                                   report="r.json"), preset_dirs=(write_shot(tmp_path / "c").parent / "my_presets",))
    assert here.to_dict() != there.to_dict()  # the paths do differ
    assert here.digest() == there.digest()


def test_what_the_config_does_changes_its_digest(tmp_path):
    base = load_config(write_shot(tmp_path / "a")).digest()
    assert load_config(write_shot(tmp_path / "b", k=0.31)).digest() != base  # the preset's values, expanded
    path = write_shot(tmp_path / "c")
    path.write_text(path.read_text().replace("[1, 48]", "[1, 47]"))
    assert load_config(path).digest() != base
    for old, new in [("action: Hand", "action: Other"), ("file: reference.blend", "file: refs/reference.blend")]:
        path = write_shot(tmp_path / new.split()[-1].replace("/", "_"))
        path.write_text(path.read_text().replace(old, new))
        assert load_config(path).digest() != base, new


def test_a_frame_range_of_one_frame_is_refused_and_of_two_frames_loads(make_config):
    text = CONFIG.format(input="shot.blend", output="o.blend", report="o.json").replace("presets: [my_presets]\n", "")
    text = text.replace("preset: mine", "preset: hair").replace("reference: {action: Hand, file: reference.blend}\n", "")
    with pytest.raises(ConfigError) as info:
        load_config(make_config(text.replace("[1, 48]", "[10, 10]")))
    assert "frame_range: empty or reversed frame range [10, 10]: end must be after start" in str(info.value)
    assert load_config(make_config(text.replace("[1, 48]", "[10, 11]"))).frame_range == (10, 11)
