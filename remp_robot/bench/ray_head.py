"""A one-machine Ray head on 127.0.0.1, owned by the process that starts it (tests, trials).

``ray start --head --block`` runs in a session of its own, on free loopback ports, with
its own ``--temp-dir``; stopping it ends that session: SIGTERM to ``ray start`` (which
then stops the GCS, the raylet, the agents and the workers), and after a bounded wait
SIGKILL to whatever of the session is left.  Unlike ``ray stop``, this touches no other
Ray instance on the machine.

Ray binds a head to the machine's outward address even when told ``127.0.0.1``;
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` is Ray's switch to keep a single-node instance on
the loopback address, and :meth:`LocalRayHead.env` sets it for the head and for drivers.

``python -m remp_robot.bench.ray_head [--num-cpus N]`` starts one, prints its address and
keeps it until Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import contextlib
import argparse
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from remp_robot import procs

log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"


def free_ports(n: int) -> list[int]:
    """``n`` distinct ports free on the loopback address right now."""
    socks, ports = [], []
    try:
        while len(ports) < n:
            s = socket.socket()
            s.bind((LOOPBACK, 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


class LocalRayHead:
    """``with LocalRayHead(num_cpus=2) as head: ... head.address ...``."""

    def __init__(self, num_cpus: int = 2, start_timeout_s: float = 90.0, stop_timeout_s: float = 20.0,
                 env: dict[str, str] | None = None):
        self.num_cpus = num_cpus
        self.start_timeout_s = start_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.extra_env = dict(env or {})
        self.address = ""
        self.temp_dir: Path | None = None
        self._proc: subprocess.Popen | None = None
        self._log: Path | None = None

    @staticmethod
    def env() -> dict[str, str]:
        """Environment for the head and for drivers: loopback only, no usage statistics."""
        return {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}

    def start(self) -> LocalRayHead:
        ray = shutil.which("ray", path=os.path.dirname(sys.executable)) or shutil.which("ray")
        if ray is None:
            raise RuntimeError("the `ray` command is not installed (./setup.sh installs it)")
        # Short: Ray puts unix sockets under it (a 107-byte path limit).
        self.temp_dir = Path(tempfile.mkdtemp(prefix="rh", dir="/tmp"))
        (gcs, client, agent_http, agent_grpc, metrics, runtime_env, node_manager, object_manager, dash_metrics,
         autoscaler_metrics) = free_ports(10)
        self.address = f"{LOOPBACK}:{gcs}"
        env = {**os.environ, **self.env(), "DASHBOARD_METRIC_PORT": str(dash_metrics),
               "AUTOSCALER_METRIC_PORT": str(autoscaler_metrics), **self.extra_env}
        env.pop("RAY_ADDRESS", None)
        cmd = [ray, "start", "--head", "--block", f"--node-ip-address={LOOPBACK}", f"--port={gcs}",
               f"--num-cpus={self.num_cpus}", "--num-gpus=0", "--include-dashboard=false", "--disable-usage-stats",
               f"--temp-dir={self.temp_dir}", f"--ray-client-server-port={client}",
               f"--dashboard-agent-listen-port={agent_http}", f"--dashboard-agent-grpc-port={agent_grpc}",
               f"--metrics-export-port={metrics}", f"--runtime-env-agent-port={runtime_env}",
               f"--node-manager-port={node_manager}", f"--object-manager-port={object_manager}"]
        self._log = self.temp_dir / "ray-start.log"
        with open(self._log, "wb") as fh:
            self._proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                          env=env, start_new_session=True,
                                          preexec_fn=procs.die_with_parent)  # SIGTERM when we die
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                raise RuntimeError(f"ray start exited ({self._proc.returncode}): {self._tail()}")
            if b"--block" in self._log.read_bytes() and self._raylet_up():
                return
            time.sleep(0.2)
        raise RuntimeError(f"the Ray head did not come up within {self.start_timeout_s:g} s: {self._tail()}")

    def _raylet_up(self) -> bool:
        return any(p.name == "raylet" for p in procs.members(self._proc.pid))

    def _tail(self) -> str:
        try:
            return self._log.read_text(errors="replace")[-600:]
        except OSError:
            return ""

    @property
    def session(self) -> int:
        """The session (and pid) of ``ray start``: every process of the head is in it."""
        return self._proc.pid if self._proc is not None else 0

    def stop(self) -> None:
        """SIGTERM to ``ray start``, bounded wait, then SIGKILL to the rest of its session."""
        if self._proc is None:
            return
        sid = self._proc.pid
        if self._proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(sid, signal.SIGTERM)
        left = procs.left_behind(sid, self.stop_timeout_s)
        if left:
            log.warning("Ray head: killing what did not stop: %s", procs.describe(left))
            procs.kill_all(sid)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(5.0)
        procs.left_behind(sid, 5.0)
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
        self._proc = None

    def __enter__(self) -> LocalRayHead:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m remp_robot.bench.ray_head", description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-cpus", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with LocalRayHead(args.num_cpus) as head:
        print(f"Ray head at {head.address} ({args.num_cpus} CPUs); drivers need "
              + " ".join(f"{k}={v}" for k, v in head.env().items()), flush=True)
        while not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
