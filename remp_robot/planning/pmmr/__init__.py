"""PMMR: parallel Monte Carlo tree search for multi-primitive rearrangement."""
from remp_robot.planning.pmmr.planner import run_pmmr

__all__ = ["run_pmmr"]
