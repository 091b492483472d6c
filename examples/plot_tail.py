"""Picture of a dynamics result: the chain as Blender plays it before and after, in world space.

    python examples/plot_tail.py BEFORE.blend AFTER.blend OUT.png --armature root --action Run \
        --bones b_Tail01_012 b_Tail02_013 b_Tail03_014 --body b_Hip_01

Left and middle: a side view (world Y-Z) strobe of the chain over the range, before
(the unanimated tail rides rigidly on the hips) and after (it trails and swings);
right: the angle between the tip bone and the body bone over time, before and after.
"""

from __future__ import annotations

import argparse
import os
import sys

import bpy
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def chain_positions(path, armature, action, bones, body, frames):
    """(frames, joints, 3) world heads then the last tail; (frames, 3) body +Y and tip +Y in world."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects[armature]
    rig.animation_data.action = bpy.data.actions[action]
    if hasattr(rig.animation_data, "action_slot") and len(rig.animation_data.action.slots):
        rig.animation_data.action_slot = rig.animation_data.action.slots[0]
    points, angles = [], []
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        pbs = [rig.pose.bones[b] for b in bones]
        row = [rig.matrix_world @ pb.head for pb in pbs] + [rig.matrix_world @ pbs[-1].tail]
        points.append([tuple(p) for p in row])
        tip = (rig.matrix_world.to_3x3() @ (pbs[-1].tail - pbs[-1].head)).normalized()
        axis = (rig.matrix_world.to_3x3() @ (rig.pose.bones[body].tail - rig.pose.bones[body].head)).normalized()
        angles.append(np.degrees(tip.angle(axis)))
    return np.array(points), np.array(angles)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("out")
    parser.add_argument("--armature", required=True)
    parser.add_argument("--action", required=True)
    parser.add_argument("--bones", nargs="+", required=True)
    parser.add_argument("--body", required=True)
    parser.add_argument("--frames", nargs=2, type=int, required=True, metavar=("START", "END"))
    args = parser.parse_args()
    frames = list(range(args.frames[0], args.frames[1] + 1))
    before, angle_before = chain_positions(args.before, args.armature, args.action, args.bones, args.body, frames)
    after, angle_after = chain_positions(args.after, args.armature, args.action, args.bones, args.body, frames)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = plt.cm.viridis(np.linspace(0, 1, len(frames)))
    for ax, points, title in ((axes[0], before, "before: tail rides on the hips"),
                              (axes[1], after, "after dynamics: tail follows through")):
        for colour, row in zip(colours, points):
            ax.plot(row[:, 1], row[:, 2], "-o", color=colour, ms=2, lw=1)
        ax.set_title(title)
        ax.set_xlabel("world Y")
        ax.set_ylabel("world Z")
        ax.set_aspect("equal")
    for ax in axes[:2]:
        ax.set_xlim(min(before[..., 1].min(), after[..., 1].min()) - 2, max(before[..., 1].max(), after[..., 1].max()) + 2)
        ax.set_ylim(min(before[..., 2].min(), after[..., 2].min()) - 2, max(before[..., 2].max(), after[..., 2].max()) + 2)
    axes[2].plot(frames, angle_before, label="before")
    axes[2].plot(frames, angle_after, label="after")
    axes[2].set_title(f"angle of {args.bones[-1]} to {args.body} (degrees)")
    axes[2].set_xlabel("frame")
    axes[2].legend()
    fig.suptitle(f"{os.path.basename(args.after)}: {args.action}, strobe coloured by frame (dark = first)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(args.out)
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit


if __name__ == "__main__":
    main()
