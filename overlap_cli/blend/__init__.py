"""The only package that imports bpy: files, actions across Blender versions, F-Curves <-> Curve arrays, backup,
the rig as Blender evaluates it. Importing it imports bpy (timed: a large share of a short run)."""

import time

from ..stdio import captured_blender_output

_started = time.perf_counter()
with captured_blender_output():  # bpy may log at import (e.g. "Using OCIO=..." when $OCIO is set)
    import bpy
IMPORT_BPY_S = time.perf_counter() - _started
BLENDER_VERSION = bpy.app.version_string
