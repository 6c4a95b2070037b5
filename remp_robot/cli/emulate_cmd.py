"""``emulate serve|fault|state``: the emulated lab cell (see ``remp_robot.emulator``)."""
from __future__ import annotations

import enum
import signal
import threading
from pathlib import Path
from typing import Optional

import typer

from remp_robot.procs import die_with_parent, set_nice
from remp_robot.cli.common import EXIT_OK, Typer, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import ConfigFile, Json, Live, Overrides, State, Verbose, setup

EMULATOR_NICE = -5  # procs.set_nice

emulate = Typer(help="An emulated UR5e + VGC-10 + D455 cell on a loopback address (for the lab path).",
                      no_args_is_help=True)
app.add_typer(emulate, name="emulate")


class Fault(str, enum.Enum):
    pstop = "pstop"
    estop = "estop"
    release = "release"
    drop = "drop"
    silent = "silent"
    vacuum_leak = "vacuum-leak"
    camera_stop = "camera-stop"
    restart = "restart"


@emulate.command("serve")
def serve(
    host: str = typer.Option(..., "--host", help="a loopback address other than 127.0.0.1, e.g. 127.0.0.5"),
    scene_path: Path = typer.Option(..., "--scene", help="the case that sets the emulated table"),
    state: State = typer.Option(State.start, "--state", help="objects at the case's start or goal"),
    config_out: Optional[Path] = typer.Option(None, "--config-out", help="write the config fragment for "
                                              "`run --backend ur --config FILE` here once every port listens"),
    cell_out: Optional[str] = typer.Option(None, "--cell-out", metavar="NAME",
                                           help="write the cell profile NAME (its cell.yaml: this emulator's "
                                                "addresses and a push rule matching the case) once every port "
                                                "listens; a cell.yaml already there is kept under history/"),
    rate: int = typer.Option(500, "--rate", help="controller / RTDE rate: 500 (e-Series) or 125"),
    version: str = typer.Option("5.15.0", "--version", help="the controller software version reported"),
    unlock_delay: float = typer.Option(5.0, "--unlock-delay", min=0.0,
                                       help="seconds before a protective stop may be unlocked (5 on a UR)"),
    modbus_port: int = typer.Option(5020, "--modbus-port", min=1, max=65535),
    frames_port: int = typer.Option(50010, "--frames-port", min=1, max=65535),
    seed: int = typer.Option(0, "--seed"),
    live: Live = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    verbose: Verbose = 0,
):
    """Serve the emulated cell until SIGINT or SIGTERM (or until the parent process dies)."""
    die_with_parent()  # no orphaned emulator
    set_nice(EMULATOR_NICE)  # a controller has a CPU of its own: not starved by planning here, where allowed
    from remp_robot.emulator.cell import EmulatedCell, EmulatorOptions, check_loopback, write_config
    from remp_robot.emulator.rtde_wire import parse_version
    from remp_robot.geometry.scene_rules import load_scene

    check_loopback(host)
    if rate not in (125, 500):
        fail_input(f"--rate {rate}: 500 or 125")
    try:
        ver = parse_version(version)
    except ValueError as e:
        fail_input(str(e))
    cfg = setup(verbose, config, overrides)
    scene = load_scene(scene_path)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda *_: stop.set())
    cell = EmulatedCell(scene, cfg, scene.goal_state if state is State.goal else scene.start_state,
                        EmulatorOptions(host, float(rate), ver, unlock_delay, modbus_port, frames_port, seed=seed))
    try:
        cell.start()
        if cell_out is not None:
            path, previous = write_profile(cell_out, cell.config_fragment(), scene, cfg)
            stderr.print(f"cell profile {cell_out}: {path}" + (f" (the previous one: {previous})" if previous else ""))
        if config_out is not None:
            write_config(config_out, cell.config_fragment())
        stderr.print(f"emulating UR5e {version} + VGC-10 + D455 on {host} ({rate} Hz; case {scene.name}, "
                     f"{state.value}); Ctrl-C stops")
        from remp_robot.cli.loop_cmds import announce_live
        from remp_robot.session.feed import live_feed

        with live_feed(live, "remp-robot emulate", announce_live(False)) as feed:
            if live is None:
                while not stop.wait(0.5):
                    pass
            else:
                from remp_robot.session.truthview import EmulatorView

                with EmulatorView(feed, cell, cfg) as view:
                    while not stop.wait(0.2):
                        view.tick()
    finally:
        cell.close()
    raise typer.Exit(EXIT_OK)


def push_rule_for(scene, cfg) -> str:
    """The rule that gives the case's own primitives from what a camera sees (the
    emulated cell's profile; a lab chooses its own), ``height`` when none does."""
    from shapely.geometry import Polygon

    pushed = [o.pushed for o in scene.objects]
    if not any(pushed):
        return "none"
    if all(pushed):
        return "all"
    by = {"height": [o.height >= cfg.loop.push_min_height_m for o in scene.objects],
          "size": [Polygon(o.polygon).area >= cfg.loop.push_min_area_m2 for o in scene.objects]}
    return next((rule for rule, got in by.items() if got == pushed), "height")


def write_profile(name: str, fragment: dict, scene, cfg):
    """The emulator's fragment merged into the profile's cell.yaml (made if missing)."""
    import yaml

    from remp_robot.config import PROFILE_SETTINGS, cell_profile, merge_data, read_fragment

    profile = cell_profile(name, must_exist=False)
    current = profile.dir / PROFILE_SETTINGS
    data = read_fragment(current).data if current.is_file() else {}
    data = merge_data(data, {**fragment, "loop": {"push_rule": push_rule_for(scene, cfg)}})
    head = ("# Cell profile settings written by `remp-robot emulate serve --cell-out` (the emulated cell's\n"
            "# addresses); edit freely: calibrations go beside it (hand_eye.yaml, table.yaml).\n")
    return profile.store(PROFILE_SETTINGS, head + yaml.safe_dump(data, sort_keys=False))


@emulate.command("fault")
def fault(
    kind: Fault = typer.Argument(..., help="pstop, estop, release, drop, silent, vacuum-leak, camera-stop, restart"),
    host: str = typer.Option(..., "--host"),
    seconds: Optional[float] = typer.Option(None, "--seconds", min=0.0,
                                            help="drop/silent/restart/camera-stop: how long"),
    as_json: Json = False,
):
    """Inject a fault into a running emulator."""
    from remp_robot.emulator.cell import ask

    ans = ask(host, {"op": "fault", "kind": kind.value, "seconds": seconds})
    finish(ans, as_json, ans.get("message", ""), bool(ans.get("ok")))


@emulate.command("state")
def state_cmd(
    host: str = typer.Option(..., "--host"),
    as_json: Json = False,
):
    """The emulated world's truth: objects against the case's goal, safety and program state."""
    from remp_robot.emulator.cell import ask

    ans = ask(host, {"op": "state"})
    if not ans.get("ok"):
        fail_input(ans.get("message", "the emulator refused"))
    st = ans["state"]
    worst = max((o["position_error_m"] for o in st["objects"].values()), default=0.0)
    finish(st, as_json, f"{'SUCCESS' if st['success'] else 'not at goal'}: worst object {worst * 1e3:.1f} mm; "
                      f"safety {st['safety_mode']}, robot {st['robot_mode']}, program "
                      f"{'running' if st['program_running'] else 'stopped'}")
