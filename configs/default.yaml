# remp-robot defaults (the paper's values where it gives them). Every key can be overridden
# with --config FILE (any subset) or --set section.key=value on the command line.
# tests/test_config.py keeps this file equal to the defaults in remp_robot/config.py.
seed: 0
geometry:
  margin_m: 0.004
  push_end_zone_m: 0.02
costs:
  pick_fixed: 0.3
  pick_per_m: 0.06
  pick_rot_m_per_rad: 0.6
  push_fixed: 0.2
  push_per_m: 0.1
robot_time:
  home_xyz_m:
  - 0.39
  - 0.12
  - 0.3
  speed_m_s: 0.25
  accel_m_s2: 1.2
  approach_speed_m_s: 0.1
  push_speed_m_s: 0.05
  push_accel_m_s2: 0.25
  wrist_speed_rad_s: 1.0
  lift_clearance_m: 0.05
  vacuum_on_s: 0.35
  vacuum_off_s: 0.25
  return_home: true
sampling:
  uniform: 16
  around_goal: 10
  around_goal_at_goal: 7
  around_current: 7
  grid_max_cells:
  - 8
  - 5
  offset_min_m: 0.03
  offset_max_m: 0.15
  rollout_uniform: 7
  rollout_around_goal: 7
  rollout_around_current: 5
  rollout_grid_fraction: 0.5
push_path:
  search_time_s: 0.3
  rollout_time_s: 0.1
  range_m: 0.3
  resolution_m: 0.01
  execute_planner: aorrtc
  execute_time_s: 0.25
  simplify_time_s: 0.3
  checks_per_s: 14000.0
  try_straight_first: true
  end_clearance_m: 0.0015
planning:
  workers: 0
  budget_s: 3.0
  max_actions: 20
  time_limit_s: 300.0
  clock: cpu
  merge_moves: true
  corridor_bound: true
hbfs:
  blocker_step_m: 0.02
  blocker_step_rad: 0.17453292519943295
  blocker_samples: 24
  random_samples: 32
  buffer_poses: 8
  retry_attempts: 10
  retry_time_s: 60.0
pmmr:
  c: 1.5
  top_k: 100
  r_o: 0.7
  push_factor: 1.1
  beta: 0.5
  gamma: 0.9
  max_depth: null
  rollout_fraction: 0.8
  base_reward: true
  widening_k: 1.0
  widening_alpha: 0.5
  max_push_targets: 4
  clearing_targets: 3
  rollout_push_search: false
  max_root_visits: 20000
  goal_child_visits: 500
  stop_at_lower_bound: true
  solution_visits: 200
  commit_when_stale: 1
  warm_start: hbfs
  warm_start_time_s: null
  warm_start_attempts: null
  ordered_start: true
  ordered_time_s: 30.0
execution:
  position_tolerance_m: 0.005
  angle_tolerance_rad: 0.05235987755982989
cell:
  workspace_size_m:
  - 0.78
  - 0.52
  workspace_in_base:
  - 0.39
  - -0.24
  - 0.0
  - 3.141592653589793
  camera_in_flange:
  - 0.0
  - 0.085
  - 0.03
  - -0.274636
  - 0.274636
  - 1.553293
  tcp_length_m: 0.16
  home_q:
  - 1.1915
  - -1.9504
  - 1.9444
  - -1.5648
  - -1.5708
  - -0.3793
  survey_height_m: 0.62
  survey_q:
  - 1.3723
  - -1.4715
  - 0.9581
  - -0.9855
  - -1.228
  - -1.7817
  survey_joint_speed_rad_s: 1.0
  fence_margin_m: 0.1
  fence_max_z_m: 0.8
gripper:
  cup_spacing_m: 0.04
  cup_radius_m: 0.01
  vacuum_pct: 60.0
  confirm_pct: 40.0
  confirm_timeout_s: 1.0
  require_both_cups: true
  press_m: 0.002
  shear_coefficient: 0.5
camera:
  width: 1280
  height: 720
  fx: 640.0
  fy: 640.0
  cx: 640.0
  cy: 360.0
  depth_scale_m: 0.0001
  min_depth_m: 0.2
  max_depth_m: 6.0
sim:
  time_step_s: 0.004166666666666667
  camera_in_flange_true:
  - 0.0
  - 0.085
  - 0.03
  - -0.274636
  - 0.274636
  - 1.553293
  mass_pick_place_kg: 0.3
  mass_push_kg: 1.5
  friction_table: 0.4
  depth_noise: true
  depth_baseline_m: 0.095
  depth_subpixel_px: 0.08
  depth_edge_dropout: 0.3
  vacuum_rise_s: 0.2
  renderer: tiny
  appearance: plain
  lighting: default
perception:
  resolution_m: 0.002
  segmenter: depth
  sam_checkpoint: null
  sam_model: vit_b
  sam_min_iou: 0.5
  table_voxel_m: 0.005
  table_ransac_m: 0.003
  table_max_tilt_rad: 0.1
  table_max_offset_m: 0.03
  min_object_height_m: 0.004
  rim_min_height_m: 0.002
  table_colour_sigmas: 4.0
  table_colour_min_delta: 8.0
  max_top_slope_rad: 0.6
  uniform_fraction: 0.95
  split_solidity_gain: 0.05
  min_object_area_m2: 0.0004
  color_edge_threshold: 20.0
  height_edge_threshold_m: 0.008
  polygon_tolerance_m: 0.002
  registration_step_rad: 0.05
  flip_tie_px: 0.6
  flip_footprint_m: 0.0025
  track_search_m: 0.03
  track_min_cover: 0.8
  match_max_cost: 1.0
  match_ambiguity_margin: 0.2
loop:
  planner: pmmr
  push_rule: scene
  push_min_area_m2: 0.02
  push_min_height_m: 0.06
  record_dir: recordings
  record_color: png
  replan_time_limit_s: 60.0
  settle_fraction: 0.7
ur:
  host: null
  timeout_s: 5.0
  frequency_hz: -1.0
  payload_kg: null
  payload_cog_m:
  - 0.0
  - 0.0
  - 0.05
  poll_s: 0.01
  stop_decel_m_s2: 2.0
  stop_decel_rad_s2: 3.0
  move_timeout_margin_s: 5.0
  require_remote_control: true
  watchdog_hz: 10.0
  ready_timeout_s: 2.0
vgc10:
  host: 192.168.1.1
  port: 502
  unit_id: 65
  timeout_s: 0.3
  hold_pct: null
  release_pct: 5.0
  release_timeout_s: 1.0
  poll_s: 0.02
  vacuum_scale_pct: 0.1
  registers:
    command_a: 0
    command_b: 1
    current_limit: 2
    vacuum_a: 258
    vacuum_b: 259
realsense:
  serial: null
  fps: 30
  visual_preset: high_accuracy
  warmup_frames: 15
  frame_timeout_s: 2.0
  name: d455
  frame_server: null
fence:
  min_z_m: -0.005
  max_linear_speed_m_s: 0.5
  max_joint_speed_rad_s: 1.5
