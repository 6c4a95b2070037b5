"""The lab cell: UR5e on ur_rtde, OnRobot VGC10 over Modbus TCP, RealSense D455.

Driver packages (``ur-rtde``, ``pymodbus``, ``pyrealsense2``) are imported on first
use, so importing this package needs none of them.  Each driver takes its config
section (``ur``, ``vgc10``, ``realsense``).  See ``docs/cell-setup.md`` (the first day) and ``docs/lab-backends.md``.
"""
