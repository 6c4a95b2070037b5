"""``run --resume SESSION``: go on towards a stopped run's goal from where the arm and the
objects are now.

A run that stopped (a protective stop unlocked on the pendant, an e-stop released and the
arm powered on again, a lost link back) is continued with the recorded session's goal
photo, config (planner, budget, push rule, cell settings, the arm's address) and seed;
the case file it was given (``--scene``) too.  Nothing of the old run's *state* is
reused: the new run connects afresh (ur-rtde's control script is uploaded again, and
``URRobot.connect`` waits for normal safety mode before it), looks at the table, and
plans from what it sees, as the loop always does.

The stopped session is **continued, not appended to**: its file was closed with the stop
and stays as it is; the new run records a new session (by default the folder
``<SESSION>-resume``, ``-resume-2`` ... beside it) whose start record names the one it
continues (``meta.resumed_from``), so both together are the whole history.

:func:`resume_inputs` reads the session and writes its goal photo, config and case to a
temporary folder that lives as long as the returned :class:`ResumeInputs`.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from remp_robot.config import load_config
from remp_robot.errors import InputError

RESUME_HELP = ("go on with a stopped run's goal photo, config, planner settings, case and seed, from where the "
               "arm and the objects are now (after the stop is unlocked); records a new session beside it "
               "(SESSION-resume) that names SESSION as the one it continues; SESSION itself is left as it was")


@dataclass
class ResumeInputs:
    """What ``run`` takes from the session: files under a temporary folder (deleted with this object)."""

    session: Path
    goal: Path
    config: Path
    scene: Path | None
    backend: str
    seed: int
    record: Path | None
    meta: dict = field(default_factory=dict)
    _tmp: tempfile.TemporaryDirectory | None = field(default=None, repr=False)

    def cleanup(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def resume_folder(session: Path) -> Path:
    """``<SESSION>-resume``, or ``-resume-2``, ``-resume-3`` ... when it exists."""
    from remp_robot.session.recorder import free_path

    return free_path(session.with_name(f"{session.name}-resume"))


def _still_running(session: Path) -> int | None:
    """The pid of a run still recording into ``session`` on this host, else None."""
    import os
    import socket

    from remp_robot.session.reader import pid_alive, read_index

    idx = read_index(session)
    pid = idx.get("pid") if isinstance(idx, dict) else None
    if (not isinstance(pid, int) or idx.get("outcome") != "running" or idx.get("host") != socket.gethostname()
            or pid == os.getpid()):
        return None
    return pid if pid_alive(pid, idx.get("host")) else None


def resume_inputs(session: Path, *, goal: Path | None = None, config: Path | None = None,
                  scene: Path | None = None, record: Path | None = None, no_record: bool = False) -> ResumeInputs:
    """The goal, config, case, backend and seed of ``session``, for a new run.

    ``config``: a YAML file merged over the session's config (``--set`` and the option
    flags of ``run`` still come after it).  ``goal`` must not be given (the goal is the
    session's); ``scene`` replaces the session's case file.  ``record``: the new session's
    folder (default :func:`resume_folder`)."""
    from remp_robot.session.reader import read_session

    session = Path(session)
    if session.name == "session.mcap":
        session = session.parent
    if goal is not None:
        raise InputError(f"--goal {goal} and --resume {session}: the goal is the session's goal photo; give one")
    pid = _still_running(session)
    if pid is not None:
        raise InputError(f"--resume {session}: that run is still going (pid {pid}): stop it first")
    rec = read_session(session)
    if "goal.png" not in rec.attachments:
        raise InputError(f"--resume {session}: the session has no goal photo (goal.png) to go on towards")
    meta = rec.start.meta or {}
    backend = str(meta.get("backend") or "ur")
    tmp = tempfile.TemporaryDirectory(prefix="remp-resume-")
    folder = Path(tmp.name)
    goal_path = folder / "goal.png"
    goal_path.write_bytes(rec.attachments["goal.png"])
    if "goal.height.png" in rec.attachments:
        (folder / "goal.height.png").write_bytes(rec.attachments["goal.height.png"])
    cfg = load_config(config, base=rec.config)
    cfg_path = folder / "config.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False), encoding="utf-8")
    scene_path = scene
    if scene_path is None and "declared_scene.json" in rec.attachments:
        scene_path = folder / "declared_scene.json"
        scene_path.write_bytes(rec.attachments["declared_scene.json"])
    if backend == "sim" and scene_path is None:
        raise InputError(f"--resume {session}: a sim session needs its case (--scene SCENE)")
    new_record = None if no_record else (record or resume_folder(session))
    steps = len(rec.steps)
    return ResumeInputs(session=session, goal=goal_path, config=cfg_path, scene=scene_path, backend=backend,
                        seed=rec.start.seed or 0, record=new_record,
                        meta={"resumed_from": str(session.resolve()), "resumed_after_steps": steps,
                              "resumed_outcome": rec.outcome}, _tmp=tmp)
