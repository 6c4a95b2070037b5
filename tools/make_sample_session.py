"""Make the sample session under recordings/sample-4.1/ (used by tests/test_session.py).

The loop on the paper's 4-object case 4.1 in the PyBullet cell, HBFS with one worker,
the camera at the D455's 848x480 mode (at 640x360 the goal view of this case splits one
object at a corner) and PNG colour frames (lossless: the replay perceives exactly what
the loop saw), written through foxglove-sdk; the session is about 3 MB:

    .venv/bin/python tools/make_sample_session.py            # -> recordings/sample-4.1

which is

    .venv/bin/python -m remp_robot.session.simrun tests/data/paper40-4.1.json recordings/sample-4.1 \
        --set camera.width=848 --set camera.height=480 --set camera.fx=424 --set camera.fy=424 \
        --set camera.cx=424 --set camera.cy=240 --set loop.planner=hbfs --set planning.workers=1
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_SETTINGS = ["camera.width=848", "camera.height=480", "camera.fx=424", "camera.fy=424", "camera.cx=424",
                   "camera.cy=240", "loop.planner=hbfs", "planning.workers=1"]


def main() -> int:
    from remp_robot.session import simrun

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "recordings" / "sample-4.1")
    ap.add_argument("--case", type=Path, default=ROOT / "tests" / "data" / "paper40-4.1.json")
    args = ap.parse_args()
    if args.out.exists():
        shutil.rmtree(args.out)
    argv = [str(args.case), str(args.out)]
    for s in SAMPLE_SETTINGS:
        argv += ["--set", s]
    return simrun.main(argv)


if __name__ == "__main__":
    sys.exit(main())
