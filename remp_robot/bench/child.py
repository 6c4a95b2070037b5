"""``python -m remp_robot.bench.child FD``: one benchmark run in a fresh interpreter.

Started by :func:`remp_robot.bench.isolation.call_spawned` in a session of its own.
Reads the pickled job from stdin and forks the run, which keeps stdin as the lifeline
(end-of-file: the supervisor is gone, so the run kills its own group and session) and
sends the answer on the pipe ``FD``.
"""
from __future__ import annotations

import importlib
import os
import pickle
import sys
import traceback
from multiprocessing.connection import Connection


def main(argv: list[str]) -> int:
    conn = Connection(int(argv[0]), readable=False)
    scene, planner, planner_module, cfg, options, path = pickle.load(sys.stdin.buffer)
    # The run itself is a grandchild of the supervisor: a Ray worker that is force-killed
    # SIGKILLs its direct children first, which would orphan a planner's workers.  This
    # process only waits; the run below holds the lifeline, which outlives it.
    pid = os.fork()
    if pid:
        conn.close()
        _, status = os.waitpid(pid, 0)
        return os.waitstatus_to_exitcode(status) & 0xFF
    from remp_robot.bench.isolation import answer, plan, watch_lifeline

    watch_lifeline(sys.stdin.fileno(), os.getppid())  # the waiter above leads the run's session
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
    answer(conn, plan, (scene, planner, cfg, options))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
