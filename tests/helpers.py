"""Helpers shared by the tests (importable as ``helpers``)."""


def chain5_config(**overrides) -> dict:
    """A valid offset config for the chain5 scene (head turn)."""
    config = {
        "version": 1,
        "input": "shot.blend",
        "output": "out.blend",
        "report": "out.json",
        "armature": "Rig",
        "action": "HeadTurn",
        "chains": {"neck": {"root": "chain.000"}},
        "pipeline": [{"pass": "offset", "falloff": "linear", "base_delay": 2.0}],
    }
    config.update(overrides)
    return config
