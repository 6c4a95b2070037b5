"""Loops that drive a backend: plan execution with the simulator's truth (``truth``) and
the percept-plan-act loop."""
