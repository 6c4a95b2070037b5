# Hand-eye calibration: the camera's optical frame in the flange frame, [x y z rx ry rz] (m, rad).
# Made by `remp-robot calibrate hand-eye` (sim, 12 views).
# Paste into a config, or pass this file with --config (a valid config fragment).
# method TSAI: AX = XB residual 0.514 mm / 0.0810 deg (mean over all pairs of 12 views); board reprojection 0.175 px
# all methods (residual mm / deg):
#   TSAI: 0.514 / 0.0810
#   PARK: 0.514 / 0.0808
#   HORAUD: 0.514 / 0.0808
#   ANDREFF: 0.757 / 0.0808
#   DANIILIDIS: 0.516 / 0.0810
# sim: 0.176 mm / 0.0607 deg from the sim's true mounting (sim.camera_in_flange_true)
cell:
  camera_in_flange: [-0.000141, 0.085075, 0.030073, -0.274140, 0.273715, 1.553824]
