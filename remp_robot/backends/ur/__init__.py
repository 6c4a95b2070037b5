"""The lab cell: UR5e on ur_rtde, OnRobot VGC10 over Modbus TCP, RealSense D455.

Driver packages (``ur-rtde``, ``pymodbus``, ``pyrealsense2``) are imported on first
use, so importing this package needs none of them.  Each driver takes its config
section (``ur``, ``vgc10``, ``realsense``).  See ``docs/cell-setup.md``.
"""
from remp_robot.backends.ur.arm import URRobot, URRtdeFactory, probe_dashboard, probe_rtde
from remp_robot.backends.ur.realsense import RealSenseCamera, frameset_to_frame
from remp_robot.backends.ur.vgc10 import VGC10Gripper, control_word

__all__ = ["URRobot", "URRtdeFactory", "probe_rtde", "probe_dashboard", "RealSenseCamera", "frameset_to_frame",
           "VGC10Gripper", "control_word"]
