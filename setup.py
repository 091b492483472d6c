"""The package list, found (pyproject.toml holds the rest): every overlap_cli package, and each bundled presets
folder ``presets/<pass>/`` as ``overlap_cli.presets.<pass>`` (its YAML files are package data)."""

from pathlib import Path

from setuptools import find_packages, setup

PRESETS = Path(__file__).resolve().parent / "presets"

setup(packages=find_packages(include=["overlap_cli", "overlap_cli.*"])
      + ["overlap_cli.presets"] + sorted(f"overlap_cli.presets.{d.name}" for d in PRESETS.iterdir() if d.is_dir()))
