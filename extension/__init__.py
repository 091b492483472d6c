"""The overlap extension's entry point: the add-on lives in the bundled engine (overlap_cli/addon)."""

from .overlap_cli.addon import register, unregister

__all__ = ["register", "unregister"]
