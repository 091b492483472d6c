"""What the benchmark runs: the paper's Table 3 scenarios on two scenes, and the whole-rig runs. Pure (no bpy).

- ``chain5``: the configs in ``examples/paper/`` exactly as they are (the 5-bone chain
  of ``examples/scenes.py``), only the input/output paths are the benchmark's own.
- ``rigify``: the same configs (same passes, presets, frame ranges and reference
  action names) with ``armature: Rig``, ``action: Perform`` and explicit chains of
  rigify control bones on the arms, spine, head and fingers. The reference actions
  ``<Scenario>_ref`` are added to the benchmark's copy of the rig by ``build.py``.
- whole rig: every keyed control of the rigify rig, split into chains along the
  hierarchy (``whole_rig_chains``): MSD on every rotation channel, and offset on
  every transform channel.

The paper's own figures (Tables 4 and 5, seconds on the authors' machine, Blender
4.1 add-on, Snow v2 rig) are kept here so the report can print them beside ours.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
PAPER_CONFIGS = ROOT / "examples" / "paper"


@dataclass(frozen=True)
class Paper:
    """One row of the paper's Table 5 (and Table 4 where it has the row): as printed, plus numbers to compare."""

    keys: str
    msdeval: str
    time: str
    time_s: float | None  # the mean time in seconds we compare with (the middle of a printed range)


@dataclass(frozen=True)
class Scenario:
    config: str  # stem of the config in examples/paper/
    scenario: str  # the paper's Table 3 scenario
    mode: str  # the paper's Table 5 mode row
    preset: str  # the paper's Table 5 preset sub-row
    action: str  # chain5 action (the rigify scene has one action, "Perform")
    paper: Paper


MODES = ("Offset", "Offset + Overshoot", "MSD Physics")
# Table 5 mode rows (aggregates) as printed.
PAPER_MODE = {
    "Offset": Paper("20 ± 0", "0.0031 ± 0.0002", "0.57 ± 0.05 s", 0.57),
    "Offset + Overshoot": Paper("28 ± 0.5", "0.0025 ± 0.0004", "0.9 ± 0.1 s", 0.9),
    "MSD Physics": Paper("1,250 ± 15", "0.0011 ± 0.0001", "2.1 ± 0.3 s", 2.1),
}
PAPER_BAKE = Paper("204 ± 0", "n/a", "32 ± 4.0 s", 32.0)  # "Baking konvensional", Quick Bow & Rise, n=3

SCENARIOS: tuple[Scenario, ...] = (
    Scenario("bowrise_offset_linear", "Quick Bow & Rise", "Offset", "Linear", "BowRise",
             Paper("20", "0.0030 ± 0.0002", "0.5 s", 0.5)),
    Scenario("bowrise_offset_ease_in", "Quick Bow & Rise", "Offset", "Ease-In", "BowRise",
             Paper("20", "0.0032 ± 0.0002", "0.6 s", 0.6)),
    Scenario("bowrise_offset_ease_out", "Quick Bow & Rise", "Offset", "Ease-Out", "BowRise",
             Paper("20", "0.0031 ± 0.0002", "0.58 ± 0.03 s (T4)", 0.58)),
    Scenario("armswing_offset_overshoot_soft", "Walk Cycle Arm Swing", "Offset + Overshoot", "Soft", "ArmSwing",
             Paper("28", "0.0021 ± 0.0003", "0.80 ± 0.05 s (T4)", 0.80)),
    Scenario("armswing_offset_overshoot_medium", "Walk Cycle Arm Swing", "Offset + Overshoot", "Medium", "ArmSwing",
             Paper("28", "0.0025 ± 0.0004", "0.9 s", 0.9)),
    Scenario("armswing_offset_overshoot_hard", "Walk Cycle Arm Swing", "Offset + Overshoot", "Hard", "ArmSwing",
             Paper("28", "0.0030–0.0035 ± 0.0005", "0.9–1.0 s", 0.95)),
    Scenario("headturn_offset_overshoot_hard", "Abrupt Head Turn", "Offset + Overshoot", "Hard", "HeadTurn",
             Paper("28", "0.0030–0.0035 ± 0.0005", "0.9–1.0 s", 0.95)),
    Scenario("fingers_msd_hair", "Relaxed Fingers", "MSD Physics", "Hair", "Fingers",
             Paper("1,250", "0.0009 ± 0.0001", "1.5 ± 0.1 s (T4)", 1.5)),
    Scenario("fingers_msd_cloth", "Relaxed Fingers", "MSD Physics", "Cloth", "Fingers",
             Paper("1,250", "0.0010 ± 0.0001", "2.0 s", 2.0)),
    Scenario("fingers_msd_tail", "Relaxed Fingers", "MSD Physics", "Tail/Fin", "Fingers",
             Paper("1,250", "0.0011 ± 0.0001", "1.8 s", 1.8)),
    Scenario("fingers_msd_body", "Relaxed Fingers", "MSD Physics", "Body/Arm", "Fingers",
             Paper("1,250", "0.0012–0.0015 ± 0.0002", "4.0 ± 0.2 s (T4)", 4.0)),
    Scenario("impact_msd_body_offset_linear", "Impact Reaction", "MSD Physics", "Body/Arm + Linear offset", "Impact",
             Paper("1,250", "0.0012–0.0015 ± 0.0002", "5.0 ± 0.2 s (T4)", 5.0)),
)
BY_CONFIG = {s.config: s for s in SCENARIOS}
# The scenario whose curves are drawn, one per mode (bench/out/*.png).
PLOTTED = ("bowrise_offset_ease_out", "headturn_offset_overshoot_hard", "fingers_msd_hair",
           "impact_msd_body_offset_linear")

# ----------------------------------------------------------------------------- the rigify rig
RIG = "Rig"
RIG_ACTION = "Perform"
RIG_FRAMES = 250
_ARM = ("shoulder", "upper_arm_fk", "forearm_fk", "hand_fk")
ARMS = {f"arm_{s}": [f"{b}.{s}" for b in _ARM] for s in ("L", "R")}
SPINE = {"spine": ["spine_fk.001", "spine_fk.002", "spine_fk.003", "neck", "head"]}
HEAD = {"head": ["spine_fk.003", "neck", "head"]}
FINGERS = {
    f"{finger}_{side}": [f"{finger}.0{i}.{side}" for i in (1, 2, 3)] if finger == "thumb"
    else [f"f_{finger}.0{i}.{side}" for i in (1, 2, 3)]
    for side in ("L", "R") for finger in ("thumb", "index", "middle", "ring", "pinky")
}
# Table 3 scenario -> explicit chains of control bones (root first). Mechanism bones sit between them.
RIGIFY_CHAINS: dict[str, dict[str, list[str]]] = {
    "Walk Cycle Arm Swing": ARMS,
    "Quick Bow & Rise": SPINE,
    "Abrupt Head Turn": HEAD,
    "Relaxed Fingers": FINGERS,
    "Impact Reaction": {**SPINE, **ARMS},
}
# Reference action per scenario, in the rigify file (same names as in chain5).
REFERENCE_OF = {s.scenario: f"{s.action}_ref" for s in SCENARIOS}
ACTION_OF = {s.scenario: s.action for s in SCENARIOS}


def scenario_names() -> list[str]:
    seen: list[str] = []
    for s in SCENARIOS:
        if s.scenario not in seen:
            seen.append(s.scenario)
    return seen


def paper_config(stem: str) -> dict:
    return yaml.safe_load((PAPER_CONFIGS / f"{stem}.yaml").read_text())


def rigify_config(stem: str) -> dict:
    """The paper config ``stem`` retargeted to the rigify rig (same passes, presets, frame range, reference)."""
    data = paper_config(stem)
    scenario = BY_CONFIG[stem].scenario
    data.update(armature=RIG, action=RIG_ACTION, chains={k: list(v) for k, v in RIGIFY_CHAINS[scenario].items()},
                reference={"action": REFERENCE_OF[scenario]})
    for key in ("input", "output", "report"):
        data.pop(key, None)
    return data


def whole_rig_chains(bones: list[str], parents: dict[str, str | None], keyed: set[str]) -> dict[str, list[str]]:
    """Split the keyed bones into chains along the hierarchy; every keyed bone is in exactly one chain.

    ``bones`` in armature order (parents first). A bone continues the chain of its
    nearest keyed ancestor when that ancestor is the chain's last bone (the first
    child met continues it); otherwise it starts a new chain. Unkeyed (mechanism)
    bones in between are passed over, as with an explicit chain list.
    """
    chain_of: dict[str, list[str]] = {}
    chains: list[list[str]] = []
    for bone in bones:
        if bone not in keyed:
            continue
        ancestor = parents.get(bone)
        while ancestor is not None and ancestor not in keyed:
            ancestor = parents.get(ancestor)
        if ancestor is not None and chain_of[ancestor][-1] == ancestor:
            chain = chain_of[ancestor]
            chain.append(bone)
        else:
            chain = [bone]
            chains.append(chain)
        chain_of[bone] = chain
    return {f"c{i:03d}_{chain[0]}": chain for i, chain in enumerate(chains)}


def whole_rig_config(kind: str, chains: dict[str, list[str]]) -> dict:
    """``kind`` "msd": every rotation channel of every keyed control (msd's default channels); "offset": every
    transform channel (offset's default channels)."""
    pipeline = {"msd": [{"pass": "msd", "preset": "hair"}],
                "offset": [{"pass": "offset", "preset": "linear", "base_delay": 2.0}]}[kind]
    return {"version": 1, "armature": RIG, "action": RIG_ACTION, "frame_range": [1, RIG_FRAMES],
            "chains": chains, "pipeline": pipeline}


def write_config(data: dict, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass
class Plan:
    """What one run of the benchmark does (from the command line)."""

    runs: int = 3  # the paper's n
    target_runs: int = 7  # runs behind each target's median (>= 5)
    rigify: bool = True
    bake: bool = True
    naive: bool = True
    plots: bool = True
    cli_runs: int = 7
    configs: tuple[str, ...] = field(default_factory=lambda: tuple(s.config for s in SCENARIOS))
