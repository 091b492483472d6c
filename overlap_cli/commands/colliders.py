"""``overlap colliders``: fit a collider group to the body skinned to an armature and write it as a config's
``colliders:`` YAML a user can review, edit and paste (``engine.fit_auto_colliders``, what ``group: auto`` does at
each run). Never changes the .blend."""

from __future__ import annotations

from pathlib import Path

from .. import engine
from ..blend import scene
from ..blend.rig import BlenderRig
from ..collider_fit import Fit, colliders_yaml
from ..config import AutoColliders
from ..errors import InputError


def fit_colliders(path: Path, *, armature: str | None, spec: AutoColliders, group: str) -> tuple[str, list[Fit]]:
    """Open ``path`` and fit ``spec`` to the body of ``armature`` (None: the file's only one): the YAML text and
    the fits. An error when no capsule is fitted (exit 1)."""
    scene.check_blend_file(path)
    scene.open_blend(path)
    where = f"{path} --armature" if armature else str(path)
    obj = scene.find_armature(armature, where)
    rig = BlenderRig(obj, None)
    fits, meshes = engine.fit_auto_colliders(obj, spec, metres_per_unit=rig.metres_per_unit)
    if not meshes:
        raise InputError(f"armature {scene.label(obj)} deforms no mesh (no Armature modifier uses it)", where=str(path))
    if not any(f.capsule for f in fits):
        why = ("no deform bone matches the --include/--exclude patterns" if not fits else
               "; ".join(f"{f.bone}: {f.why}" for f in fits[:4]))
        raise InputError(f"no capsule fitted for armature {scene.label(obj)}: {why}", where=str(path))
    source = f"{path.name}, armature {scene.label(obj)}, meshes {', '.join(meshes)}"
    return colliders_yaml(group, fits, percentile=spec.percentile, min_weight=spec.min_weight,
                          source=source), fits
