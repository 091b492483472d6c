"""Write the example scenes: ``python examples/build_scenes.py --out examples/data``."""

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scenes  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "data")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    print(scenes.build_chain5(args.out / "chain5.blend"))
    print(*scenes.played_copies(args.out / "chain5.blend", args.out), sep="\n")
    print(scenes.build_fox(args.out / "fox.blend"))
    print(scenes.build_fox_untailed(args.out / "fox_untailed.blend"))
    print(scenes.build_mocap(args.out / "mocap.blend"))
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit


if __name__ == "__main__":
    main()
