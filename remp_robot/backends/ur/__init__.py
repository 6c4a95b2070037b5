"""The lab cell: UR5e on ur_rtde, OnRobot VGC10 over Modbus TCP, RealSense D455.

Driver packages (``ur-rtde``, ``pymodbus``, ``pyrealsense2``) are imported on first
use, so importing this package needs none of them.  See ``docs/cell-setup.md``.
"""
from remp_robot.backends.ur.arm import URConnection, URRobot, URRtdeFactory, probe_dashboard, probe_rtde
from remp_robot.backends.ur.realsense import RealSenseCamera, RealSenseSettings, frameset_to_frame
from remp_robot.backends.ur.vgc10 import (URToolVacuum, URToolVacuumSettings, VGC10Gripper, VGC10Registers,
                                          VGC10Settings, control_word)

__all__ = ["URConnection", "URRobot", "URRtdeFactory", "probe_rtde", "probe_dashboard", "RealSenseCamera",
           "RealSenseSettings", "frameset_to_frame", "VGC10Gripper", "VGC10Settings", "VGC10Registers",
           "URToolVacuum", "URToolVacuumSettings", "control_word"]
