"""``python -m remp_robot.bench.child FD``: one benchmark run in a fresh interpreter.

Started by :func:`remp_robot.bench.isolation.call_spawned` in a session of its own.
Reads the pickled job from stdin, keeps stdin as the lifeline (end-of-file: the
supervisor is gone, so the run kills its own group and session), and sends the answer
on the pipe ``FD``.
"""
from __future__ import annotations

import importlib
import pickle
import sys
import traceback
from multiprocessing.connection import Connection


def main(argv: list[str]) -> int:
    conn = Connection(int(argv[0]), readable=False)
    scene, planner, planner_module, cfg, options, path = pickle.load(sys.stdin.buffer)
    from remp_robot.bench.isolation import plan_and_answer, watch_lifeline

    watch_lifeline(sys.stdin.fileno())
    for p in path:
        if p not in sys.path:
            sys.path.append(p)
    if planner_module:
        try:
            importlib.import_module(planner_module)  # registers the planner (plug-ins, tests)
        except Exception as e:  # noqa: BLE001 - the supervisor makes it a crash row
            conn.send(("error", f"cannot import {planner_module}: {type(e).__name__}: {e}",
                       traceback.format_exc(), 0.0))
            conn.close()
            return 1
    plan_and_answer(conn, scene, planner, cfg, options)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
