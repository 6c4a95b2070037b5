"""The loop: one engine (``engine.run_loop``) with observers (``observe``: the camera,
live or recorded; ``truth``: the simulator's state)."""
