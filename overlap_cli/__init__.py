"""overlap: follow-through and overlapping action on Blender F-Curves, as a batch CLI."""

__version__ = "0.1.0"
