# Table calibration: the workspace frame in the robot's base frame, [x y z yaw] (m, rad).
# Made by `remp-robot calibrate table` (sim, board views).
# Paste into a config, or pass this file with --config (a valid config fragment).
# table tilt against the base xy plane 0.031 deg (not modelled)
# spread over 4 views: 0.196 mm / 0.0362 deg
# sim: 0.281 mm / 0.0260 deg (yaw) from the sim's table
cell:
  workspace_in_base: [0.390152, -0.240211, 0.000105, 3.141140]
