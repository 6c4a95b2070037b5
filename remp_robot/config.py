"""Configuration: typed, validated sections with the paper's values as defaults.

``configs/default.yaml`` spells these defaults out.  A config is made in layers, merged
key by key (:func:`compose`): the defaults, a cell profile's files (``--cell NAME``:
``cells/NAME/cell.yaml``, ``hand_eye.yaml``, ``table.yaml``), each YAML file passed with
``--config`` in order, then ``--set section.key=value`` overrides.  A later layer changes
only the keys it names; :class:`LoadedConfig` says which layer each key came from.
Unknown keys are errors.
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Iterator, Literal, Sequence

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from remp_robot.errors import ConfigError

log = logging.getLogger(__name__)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


_Positive = Annotated[float, Field(gt=0)]


class GeometryConfig(_Section):
    margin_m: float = Field(0.004, ge=0.0, le=0.05, description="clearance kept between objects by planners")
    push_end_zone_m: float | None = Field(0.02, ge=0.0, description="a pair the case sets closer than the margin "
                                          "keeps only that closeness where a push path's footprint lies within "
                                          "this of its footprint at the path's start or end; elsewhere on the path "
                                          "the full margin (a pushed object lags and turns behind the cups). "
                                          "null: the closer margin along the whole path")


class CostConfig(_Section):
    """The planner's unitless action cost (the authors' values).

    pick-n-place: ``pick_fixed + pick_per_m * max(d_xy, pick_rot_m_per_rad * |dtheta|)``;
    push: ``push_fixed + push_per_m * path length``.
    """

    pick_fixed: float = Field(0.3, ge=0)
    pick_per_m: float = Field(0.06, ge=0)
    pick_rot_m_per_rad: float = Field(0.6, ge=0)
    push_fixed: float = Field(0.2, ge=0)
    push_per_m: float = Field(0.1, ge=0)


class RobotTimeConfig(_Section):
    """Motion-time model of the UR5e + VGC-10 cell (see docs/robot-time.md)."""

    home_xyz_m: tuple[float, float, float] = (0.39, 0.12, 0.30)
    speed_m_s: float = Field(0.25, gt=0, description="Cartesian travel speed (moveL)")
    accel_m_s2: float = Field(1.2, gt=0)
    approach_speed_m_s: float = Field(0.10, gt=0, description="vertical moves between carry height and an object")
    push_speed_m_s: float = Field(0.05, gt=0, description="drag speed at table height")
    push_accel_m_s2: float = Field(0.25, gt=0)
    wrist_speed_rad_s: float = Field(1.0, gt=0, description="tool rotation rate")
    lift_clearance_m: float = Field(0.05, ge=0, description="travel height of the TCP, and of a carried object's underside, above the tallest object")
    vacuum_on_s: float = Field(0.35, ge=0, description="valve open to grip confirmed")
    vacuum_off_s: float = Field(0.25, ge=0, description="release")
    return_home: bool = True


class SamplingConfig(_Section):
    """Counts of the paper's four sampling criteria, per object and state."""

    uniform: int = Field(16, ge=0)
    around_goal: int = Field(10, ge=0)
    around_goal_at_goal: int = Field(7, ge=0)
    around_current: int = Field(7, ge=0)
    grid_max_cells: tuple[int, int] = (8, 5)
    offset_min_m: float = Field(0.03, ge=0)
    offset_max_m: float = Field(0.15, gt=0)
    rollout_uniform: int = Field(7, ge=0)
    rollout_around_goal: int = Field(7, ge=0)
    rollout_around_current: int = Field(5, ge=0)
    rollout_grid_fraction: float = Field(0.5, ge=0, le=1)


class PushPathConfig(_Section):
    """OMPL push-path planning in SE(2)."""

    search_time_s: float = Field(0.3, gt=0, description="RRT-Connect bound during search/expansion")
    rollout_time_s: float = Field(0.1, gt=0, description="RRT-Connect bound in rollouts")
    range_m: float = Field(0.3, gt=0)
    resolution_m: float = Field(0.01, gt=0, description="OMPL motion-check step")
    execute_planner: Literal["rrtstar", "informed_rrtstar", "aorrtc", "bitstar"] = "aorrtc"
    execute_time_s: float = Field(0.25, gt=0, description="time for the executed path's optimising planner")
    simplify_time_s: float = Field(0.3, ge=0)
    checks_per_s: float = Field(14000.0, gt=0, description="under planning.clock cpu: OMPL validity checks "
                                "a second of a push-path bound stands for (a query's work, not its CPU "
                                "time, bounds it, so a seed gives the same path under load)")
    try_straight_first: bool = True
    end_clearance_m: float = Field(0.0015, ge=0, description="no move ends closer than this to an object the "
                                   "case sets closer than its margin where a push will pass (a push ending there, "
                                   "or one starting from there later), unless both are then at their goals: "
                                   "perception's worst outline error (1.45 mm)")


class PlanningConfig(_Section):
    """How a planning run is run, for every planner and verb (plan, sim, run, bench).

    The per-planner sections (``hbfs``, ``pmmr``) hold only algorithm parameters.
    Options given on the command line (``--workers``, ``--budget``, ``--max-actions``,
    ``--time-limit``) take precedence; a run is never unbounded (``time_limit_s``).
    """

    workers: int = Field(0, ge=0, description="planner worker processes; 0 = every core, 1 = in-process")
    budget_s: float = Field(3.0, gt=0, description="seconds per decision: PMMR's search (PMMR-X), "
                                                   "HBFS's bound on one decision")
    max_actions: int = Field(20, ge=1, description="a plan stops (unsolved) after this many actions")
    time_limit_s: float = Field(300.0, gt=0, description="bound on one whole planning run (s, always wall-clock)")
    clock: Literal["cpu", "wall"] = Field("cpu", description="what budgets count: CPU seconds of each "
                                          "process (cpu: a loaded machine does not shorten the search) "
                                          "or elapsed seconds (wall); planning/clock.py")
    merge_moves: bool = Field(True, description="merge a solved plan's needless moves: two moves of one "
                              "object become one where the actions between allow it (planning/refine.py)")
    corridor_bound: bool = Field(True, description="a plan longer than the lower bound is checked against the "
                                 "corridor bound, and a search stops once it has that length "
                                 "(planning/corridor_bound.py)")


class HBFSConfig(_Section):
    blocker_step_m: float = Field(0.02, gt=0)
    blocker_step_rad: float = Field(math.radians(10.0), gt=0)
    blocker_samples: int = Field(24, ge=0, description="sampled poses when no step toward the goal is free")
    random_samples: int = Field(32, ge=1)
    buffer_poses: int = Field(8, ge=0, description="parking poses in the largest free regions per blocker")
    retry_attempts: int = Field(10, ge=1, description="HBFS runs (new seeds) a plan tries until one solves")
    retry_time_s: float = Field(60.0, gt=0, description="their bound together after the first (planning.clock)")


class PMMRConfig(_Section):
    """Parallel MCTS for multi-primitive rearrangement (paper Sec. IV-C/D)."""

    c: float = Field(1.5, ge=0, description="exploration constant of Eq. 2")
    top_k: int = Field(100, ge=1, description="Q is the mean of the top-k rewards")
    r_o: float = Field(0.7, ge=0, description="reward per object at goal")
    push_factor: float = Field(1.1, ge=0, description="r_o multiplier for push objects")
    beta: float = Field(0.5, gt=0, le=1, description="weight of the best intermediate reward")
    gamma: float = Field(0.9, gt=0, le=1, description="discount per action")
    max_depth: int | None = Field(None, ge=1, description="tree depth D; None = 2 N + 2")
    rollout_fraction: float = Field(0.8, gt=0, le=1, description="rollout length = round(fraction * D)")
    base_reward: bool = Field(True, description="subtract R_b = R_o(root) (Table II ablation: off)")
    widening_k: float = Field(1.0, gt=0, description="children allowed = ceil(k * visits^alpha)")
    widening_alpha: float = Field(0.5, ge=0, le=1)
    max_push_targets: int = Field(4, ge=0, description="non-straight push targets per object and node")
    clearing_targets: int = Field(3, ge=0, description="buffer poses per blocker of a stuck push corridor, "
                                  "tried right after the direct-to-goal moves")
    rollout_push_search: bool = Field(False, description="rollouts may plan curved pushes with OMPL "
                                      "(else straight pushes only: the smaller rollout action space)")
    max_root_visits: int = Field(20000, ge=1)
    goal_child_visits: int = Field(500, ge=1, description="stop once a depth-1 goal child has this many root visits")
    stop_at_lower_bound: bool = Field(True, description="stop when a found solution has the lower-bound length")
    solution_visits: int = Field(200, ge=0, description="root visits to keep searching after a first solution")
    commit_when_stale: int = Field(1, ge=0, description="receding: commit the best solution whole after this "
                                   "many decisions in a row that did not shorten it (0: decide every action)")
    warm_start: Literal["hbfs", "none"] = Field("hbfs", description="seed the tree with an HBFS solution")
    warm_start_time_s: float | None = Field(None, gt=0, description="time bound of the warm-start HBFS "
                                            "retries (planning.clock); null: hbfs.retry_time_s, as an HBFS plan's")
    warm_start_attempts: int | None = Field(None, ge=1, description="HBFS seeds tried for the warm start until "
                                            "one solves; null: hbfs.retry_attempts, as an HBFS plan's")
    ordered_start: bool = Field(True, description="before the HBFS warm start, try the park-then-order "
                                "construction (planning/ordered.py); a plan at the lower bound skips HBFS")
    ordered_time_s: float = Field(30.0, gt=0, description="bound of that construction (planning.clock)")


class CellConfig(_Section):
    """Where things are in the cell: the table in the robot's base frame, the tool and
    the camera on the flange (the results of calibration; defaults = the sim cell)."""

    workspace_size_m: tuple[_Positive, _Positive] = Field(
        (0.78, 0.52), description="the table (workspace) width along x and depth along y, metres: goal photos and "
                                  "cases of another size are refused; the fence and calibration are sized from it")
    workspace_in_base: tuple[float, float, float, float] = Field(
        (0.39, -0.24, 0.0, math.pi),
        description="x, y, z (m) and yaw (rad) of the workspace frame in the base frame: "
                    "the base stands 0.24 m in front of the table's y = 0 edge, centred")
    camera_in_flange: tuple[float, float, float, float, float, float] = Field(
        (0.0, 0.085, 0.03, -0.274636, 0.274636, 1.553293),
        description="hand-eye: the camera's OpenCV optical frame in the flange frame, [x y z rx ry rz] "
                    "(the D455 beside the tool, tilted 20 deg away from it so the cups stay out of view)")
    tcp_length_m: float = Field(0.16, gt=0, description="flange to the cup tips along the tool axis")
    home_q: tuple[float, float, float, float, float, float] = Field(
        (1.1915, -1.9504, 1.9444, -1.5648, -1.5708, -0.3793),
        description="joint angles of the start/park pose (rad): TCP over robot_time.home_xyz_m, tool down")
    survey_height_m: float = Field(0.62, gt=0, description="camera height over the table centre for a capture")
    survey_q: tuple[float, float, float, float, float, float] | None = Field(
        (1.3723, -1.4715, 0.9581, -0.9855, -1.228, -1.7817),
        description="joints of the survey pose, reached by moveJ so the arm takes the same posture every time "
                    "(IK from other poses can fold the arm into the camera's view); None: moveL to the pose that "
                    "puts the camera survey_height_m over the table centre (these joints, for the default cell)")
    survey_joint_speed_rad_s: float = Field(1.0, gt=0)
    fence_margin_m: float = Field(0.10, ge=0, description="TCP box: the workspace grown by this on each side")
    fence_max_z_m: float = Field(0.80, gt=0, description="TCP box top above the table")


class GripperConfig(_Section):
    """OnRobot VGC-10 with two cups (channels A and B)."""

    cup_spacing_m: float = Field(0.04, gt=0, description="centre distance between the two cups")
    cup_radius_m: float = Field(0.01, gt=0)
    vacuum_pct: float = Field(60.0, gt=0, le=80, description="target vacuum (% of full vacuum)")
    confirm_pct: float = Field(40.0, gt=0, le=80, description="vacuum that confirms a grip")
    confirm_timeout_s: float = Field(1.0, gt=0)
    require_both_cups: bool = Field(True, description="grip only when both cups seal on the top face")
    press_m: float = Field(0.002, ge=0, description="how far the cups are pressed into the top face")
    shear_coefficient: float = Field(0.5, gt=0, description="lateral holding force / normal holding force")


class CameraConfig(_Section):
    """The wrist RGB-D camera (RealSense D455, colour-aligned depth)."""

    width: int = Field(1280, gt=0)
    height: int = Field(720, gt=0)
    fx: float = Field(640.0, gt=0)
    fy: float = Field(640.0, gt=0)
    cx: float = 640.0
    cy: float = 360.0
    depth_scale_m: float = Field(0.0001, gt=0)
    min_depth_m: float = Field(0.2, gt=0)
    max_depth_m: float = Field(6.0, gt=0)


class SimConfig(_Section):
    """The PyBullet cell (ground truth the calibration must recover, physics, noise)."""

    time_step_s: float = Field(1.0 / 240.0, gt=0)
    camera_in_flange_true: tuple[float, float, float, float, float, float] = (0.0, 0.085, 0.03, -0.274636, 0.274636,
                                                                              1.553293)
    mass_pick_place_kg: float = Field(0.3, gt=0, description="default mass when a case gives none")
    mass_push_kg: float = Field(1.5, gt=0)
    friction_table: float = Field(0.4, ge=0)
    depth_noise: bool = True
    depth_baseline_m: float = Field(0.095, gt=0, description="D455 stereo baseline")
    depth_subpixel_px: float = Field(0.08, ge=0, description="disparity noise (std, px)")
    depth_edge_dropout: float = Field(0.3, ge=0, le=1, description="chance a pixel on a depth edge reads 0")
    vacuum_rise_s: float = Field(0.2, gt=0, description="time constant of the vacuum build-up")
    renderer: Literal["tiny", "egl"] = "tiny"
    appearance: Literal["plain", "printed", "one_color", "thin", "thin_printed"] = Field(
        "plain", description="how the objects look (backends/sim/appearance.py): flat colours, book-cover-like "
                             "printed tops, one colour for all, thin (heights x 0.3, >= 8 mm), thin and printed")
    lighting: Literal["default", "side", "dim", "warm"] = Field("default", description="light of the camera renders")


class ExecutionConfig(_Section):
    """When an executed rearrangement counts as done."""

    position_tolerance_m: float = Field(0.005, gt=0, description="object centroid within this of its goal")
    angle_tolerance_rad: float = Field(math.radians(3.0), gt=0, description="and turned within this")


class PerceptionConfig(_Section):
    """From one RGB-D frame to the objects on the table (remp_robot.perception)."""

    resolution_m: float = Field(0.002, gt=0, le=0.02, description="top-down view: metres per pixel")
    segmenter: str = Field("depth", description="a registered segmenter: depth | sam (see perception.segment)")
    sam_checkpoint: str | None = Field(None, description="segment-anything checkpoint file (sam_vit_b_01ec64.pth); "
                                       "None = random weights (tests and timing only)")
    sam_model: Literal["vit_b", "vit_l", "vit_h"] = "vit_b"
    sam_min_iou: float = Field(0.5, ge=0, le=1, description="a SAM mask agreeing less than this with its depth "
                                                             "cluster is not used (the cluster is kept, with a warning)")
    table_voxel_m: float = Field(0.005, gt=0, description="voxel size of the cloud for the table-plane RANSAC")
    table_ransac_m: float = Field(0.003, gt=0, description="RANSAC inlier distance of the table plane")
    table_max_tilt_rad: float = Field(0.1, gt=0, description="largest plausible correction of the table's tilt")
    table_max_offset_m: float = Field(0.03, gt=0, description="largest plausible correction of the table's height")
    min_object_height_m: float = Field(0.004, gt=0, description="cells whose mean height (3x3 median) is above "
                                                                  "this are objects")
    rim_min_height_m: float = Field(0.002, ge=0, description="a low cell next to an object, raised at least this "
                                                              "and not table-coloured, is the object's rim")
    table_colour_sigmas: float = Field(4.0, gt=0, description="not table-coloured: farther than this many robust "
                                                              "spreads from the table's median Lab")
    table_colour_min_delta: float = Field(8.0, gt=0, description="... and at least this CIE Lab distance")
    max_top_slope_rad: float = Field(0.6, gt=0, description="cells whose local normal tilts more than this are "
                                                            "no part of a top (side walls, depth edges)")
    uniform_fraction: float = Field(0.95, gt=0, le=1, description="a part is one colour when this share of its cells "
                                                                  "is within half color_edge_threshold of its median")
    split_solidity_gain: float = Field(0.05, ge=0, description="a patch splits along colour only when each part is "
                                                               "this much more convex (solidity) than the patch")
    min_object_area_m2: float = Field(4e-4, gt=0, description="smaller regions are dropped as noise")
    color_edge_threshold: float = Field(20.0, gt=0, description="CIE Lab difference between neighbouring cells "
                                                               "that may split touching objects (see split_*)")
    height_edge_threshold_m: float = Field(0.008, gt=0, description="height step between neighbouring cells "
                                                                    "that splits touching objects")
    polygon_tolerance_m: float = Field(0.002, ge=0, description="Douglas-Peucker tolerance of the outlines")
    registration_step_rad: float = Field(0.05, gt=0, le=0.5, description="coarse angle step of the registration")
    flip_tie_px: float = Field(0.6, ge=0, description="registration: turns whose outline fit is within this (mean "
                                                      "pixels) of the best are told apart by the top's appearance")
    flip_footprint_m: float = Field(0.0025, ge=0, description="goal photo: such a turn that no print settles and "
                                                              "that moves the outline at most this far is read at the "
                                                              "smallest turn from the start; farther, the best fit "
                                                              "stands")
    track_search_m: float = Field(0.03, gt=0, description="later looks: a known object is searched this far around "
                                                          "where it is expected")
    track_min_cover: float = Field(0.8, gt=0, le=1, description="later looks: a known footprint counts as found when "
                                                                "this share of it is seen at its height")
    match_max_cost: float = Field(1.0, gt=0, description="association: pairs costing more are not the same object")
    match_ambiguity_margin: float = Field(0.2, ge=0, description="association: two pairs whose swapped pairing "
                                                                  "costs less than this more are look-alikes (or "
                                                                  "refused when the objects are not alike)")


class LoopConfig(_Section):
    """The percept-plan-act loop (``remp-robot run``)."""

    planner: str = Field("pmmr", description="planner used at every decision (run settings: `planning`)")
    push_rule: Literal["scene", "size", "height", "none", "all"] = Field(
        "scene", description="which objects are pushed: as the case file says (sim), by footprint area, "
                             "by height, none or all")
    push_min_area_m2: float = Field(0.02, gt=0, description="push_rule=size: footprints at least this large")
    push_min_height_m: float = Field(0.06, gt=0, description="push_rule=height: objects at least this tall")
    record_dir: str = Field("recordings", description="where `run` records sessions (<dir>/<time>-<name>/)")
    record_color: Literal["png", "jpeg"] = Field("png", description="colour frames in sessions: png is lossless")
    replan_time_limit_s: float = Field(
        60.0, gt=0, description="bound on each plan after the first (wall seconds; the first has "
                                "planning.time_limit_s): the actions a replan found by then are executed")
    settle_fraction: float = Field(
        0.7, gt=0, le=1, description="an object counts as placed when seen within this fraction of the execution "
                                     "tolerance; the rest is left for perception error (1: the whole tolerance)")


class URConfig(_Section):
    """The lab arm over RTDE: the settings of :class:`remp_robot.backends.ur.arm.URRobot`
    (the tool length comes from ``cell.tcp_length_m``)."""

    host: str | None = Field(None, description="the robot's IP address (or --robot-ip)")
    timeout_s: float = Field(5.0, gt=0, description="bound of each connection handshake step")
    frequency_hz: float = Field(-1.0, description="RTDE frequency; -1: the controller's default (500 Hz)")
    payload_kg: float | None = Field(None, gt=0, description="None: keep the payload set on the pendant")
    payload_cog_m: tuple[float, float, float] = (0.0, 0.0, 0.05)
    poll_s: float = Field(0.01, gt=0, description="safety/grip watch period during moves")
    stop_decel_m_s2: float = Field(2.0, gt=0, description="stopL deceleration")
    stop_decel_rad_s2: float = Field(3.0, gt=0, description="stopJ deceleration")
    move_timeout_margin_s: float = Field(5.0, gt=0)
    require_remote_control: bool = Field(True, description="refuse to connect in Local mode (dashboard query)")
    watchdog_hz: float = Field(10.0, ge=0, description="RTDE watchdog during moves: the controller stops the arm "
                               "when no packet came for 1/f s (a pulled cable); 0: off")
    ready_timeout_s: float = Field(2.0, gt=0, description="connect: how long to wait for normal safety mode and "
                                   "a running arm (e.g. right after a protective stop is unlocked)")


class VGC10Registers(_Section):
    """Modbus holding registers of the VGC-10 on the Compute Box."""

    command_a: int = 0
    command_b: int = 1
    current_limit: int = 2
    vacuum_a: int = 258
    vacuum_b: int = 259


class VGC10Config(_Section):
    """The OnRobot Compute Box over Modbus TCP: the settings of
    :class:`remp_robot.backends.ur.vgc10.VGC10Gripper` (grip confirmation from ``gripper``)."""

    host: str = Field("192.168.1.1", min_length=1)
    port: int = Field(502, gt=0, lt=65536)
    unit_id: int = Field(65, ge=0, le=255)
    timeout_s: float = Field(0.3, gt=0, description="per Modbus request and the TCP connect, no retries "
                                                    "(a grip watch must not stall a move)")
    hold_pct: float | None = Field(None, gt=0, le=80, description="a held grip is lost below this (None: confirm_pct)")
    release_pct: float = Field(5.0, gt=0, description="a release is done once every channel is below this")
    release_timeout_s: float = Field(1.0, gt=0)
    poll_s: float = Field(0.02, gt=0)
    vacuum_scale_pct: float = Field(0.1, gt=0, description="register units (1/1000 relative vacuum) -> %")
    registers: VGC10Registers = VGC10Registers()


class RealSenseConfig(_Section):
    """The D455: the settings of :class:`remp_robot.backends.ur.realsense.RealSenseCamera`
    (resolution from ``camera``)."""

    serial: str | None = Field(None, description="None: the only RealSense connected")
    fps: int = Field(30, gt=0)
    visual_preset: Literal["custom", "default", "hand", "high_accuracy", "high_density", "medium_density"] | None = (
        Field("high_accuracy", description="the depth sensor's preset; None: leave the device's"))
    warmup_frames: int = Field(15, ge=0)
    frame_timeout_s: float = Field(2.0, gt=0)
    name: str = Field("d455", description="the camera's name in frames and sessions")
    frame_server: str | None = Field(None, description="HOST:PORT of an emulated cell's frame server "
                                     "(`remp-robot emulate serve`), fed through rs.software_device; None: the USB camera")


class FenceConfig(_Section):
    """The software safety envelope around every cell's arm (the box: cell.fence_margin_m /
    fence_max_z_m around cell.workspace_size_m)."""

    min_z_m: float = Field(-0.005, description="lowest TCP height over the table")
    max_linear_speed_m_s: float = Field(0.5, gt=0)
    max_joint_speed_rad_s: float = Field(1.5, gt=0)


class Config(_Section):
    seed: int = 0
    geometry: GeometryConfig = GeometryConfig()
    costs: CostConfig = CostConfig()
    robot_time: RobotTimeConfig = RobotTimeConfig()
    sampling: SamplingConfig = SamplingConfig()
    push_path: PushPathConfig = PushPathConfig()
    planning: PlanningConfig = PlanningConfig()
    hbfs: HBFSConfig = HBFSConfig()
    pmmr: PMMRConfig = PMMRConfig()
    execution: ExecutionConfig = ExecutionConfig()
    cell: CellConfig = CellConfig()
    gripper: GripperConfig = GripperConfig()
    camera: CameraConfig = CameraConfig()
    sim: SimConfig = SimConfig()
    perception: PerceptionConfig = PerceptionConfig()
    loop: LoopConfig = LoopConfig()
    ur: URConfig = URConfig()
    vgc10: VGC10Config = VGC10Config()
    realsense: RealSenseConfig = RealSenseConfig()
    fence: FenceConfig = FenceConfig()

    @model_validator(mode="before")
    @classmethod
    def _move_legacy_keys(cls, data: Any) -> Any:
        """Configs written before the ``planning`` section (recorded sessions, old YAML,
        ``--set pmmr.budget_s=3``) put its keys in ``hbfs``, ``pmmr`` or ``loop``: move them
        there (a legacy key overrides ``planning``'s value; a warning says so)."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        planning = dict(data.get("planning") or {})
        moved = []
        for section, keys in LEGACY_PLANNING_KEYS.items():
            sec = data.get(section)
            if not isinstance(sec, dict) or not any(k in sec for k in keys):
                continue
            sec = dict(sec)
            for old, new in keys.items():
                if old in sec:
                    value = sec.pop(old)
                    if value is not None:
                        planning[new] = value
                    moved.append(f"{section}.{old}")
            data[section] = sec
        if moved:
            log.warning("config keys %s are now in the planning section (planning.workers, budget_s, "
                        "max_actions); they were moved there", ", ".join(moved))
            data["planning"] = planning
        return data


# Keys that moved into ``planning`` (old section -> {old key: new key}), oldest first.
LEGACY_PLANNING_KEYS = {
    "hbfs": {"workers": "workers", "decision_budget_s": "budget_s", "max_actions": "max_actions"},
    "pmmr": {"workers": "workers", "budget_s": "budget_s", "max_actions": "max_actions"},
    "loop": {"workers": "workers", "budget_s": "budget_s", "max_actions": "max_actions"},
}


def merge_data(base: dict, over: dict) -> dict:
    """``over``'s keys merged into ``base`` key by key (nested mappings too)."""
    return _merge(base, over)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


# --- loading: files, profiles and overrides merged key by key -------------------------------
DEFAULTS = "default"
SET = "--set"
# A top-level key of a config file that is no setting: where the file came from (a
# calibration's date, method and quality figures).  The loader keeps it aside.
PROVENANCE_KEY = "provenance"
CELL_ENV = "REMP_ROBOT_CELL"
CELLS_DIR_ENV = "REMP_ROBOT_CELLS"
CELLS_DIR_DEFAULT = "cells"
# The files of a cell profile, merged in this order (a missing one is skipped).
PROFILE_SETTINGS = "cell.yaml"
PROFILE_CALIBRATIONS = {"hand-eye": "hand_eye.yaml", "table": "table.yaml"}
PROFILE_FILES = (PROFILE_SETTINGS, *PROFILE_CALIBRATIONS.values())
CALIBRATION_KEYS = {"hand-eye": "cell.camera_in_flange", "table": "cell.workspace_in_base"}
HISTORY_DIR = "history"


@dataclass(frozen=True)
class Fragment:
    """One layer of a config: its label (a file's path, ``--set``, ``default``), its keys,
    and the file's ``provenance`` block (None when it has none)."""

    source: str
    data: dict
    provenance: dict | None = None


def _leaves(data: dict, prefix: str = "") -> Iterator[str]:
    """The dotted names of the values in a nested mapping (lists are values)."""
    for k, v in data.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            yield from _leaves(v, name + ".")
        else:
            yield name


def read_fragment(path: str | Path) -> Fragment:
    """A YAML config file as a :class:`Fragment` (its ``provenance`` block set aside)."""
    path = Path(path)
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"{path}: cannot read config: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {str(e).splitlines()[0]}") from None
    if loaded is not None and not isinstance(loaded, dict):
        raise ConfigError(f"{path}: a config is a YAML mapping of sections")
    data = dict(loaded or {})
    prov = data.pop(PROVENANCE_KEY, None)
    if prov is not None and not isinstance(prov, dict):
        raise ConfigError(f"{path}: {PROVENANCE_KEY!r} is a mapping (what made the file), got {prov!r}")
    return Fragment(str(path), data, prov)


def _parse_set(item: str) -> dict:
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    key, raw = item.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    d: Any = value
    for part in reversed(key.strip().split(".")):
        if not part:
            raise ConfigError(f"--set {item!r}: empty key part")
        d = {part: d}
    return d


@dataclass(frozen=True)
class CellProfile:
    """A named cell's folder: its settings (``cell.yaml``) and calibrations
    (``hand_eye.yaml``, ``table.yaml``), earlier results under ``history/``."""

    name: str
    dir: Path

    def files(self) -> list[Path]:
        """The profile's config files that exist, in merge order."""
        return [self.dir / f for f in PROFILE_FILES if (self.dir / f).is_file()]

    def calibration_file(self, kind: str) -> Path:
        return self.dir / PROFILE_CALIBRATIONS[kind]

    def exists(self) -> bool:
        return self.dir.is_dir()

    def store(self, filename: str, text: str) -> tuple[Path, Path | None]:
        """Write ``filename`` into the profile (made if missing).  A file already there is
        first moved to ``history/<name>-<its date>.yaml``, never overwritten: returns the
        new file and where the previous one went (None when there was none)."""
        from remp_robot.model.files import atomic_write

        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.dir / filename
        previous = None
        if path.is_file():
            previous = self._history_path(path)
            previous.parent.mkdir(exist_ok=True)
            os.replace(path, previous)
        return atomic_write(path, text), previous

    def history(self, filename: str) -> list[Path]:
        """Earlier versions of ``filename``, oldest first."""
        stem = Path(filename).stem
        return sorted((self.dir / HISTORY_DIR).glob(f"{stem}-*{Path(filename).suffix}"))

    def _history_path(self, path: Path) -> Path:
        from datetime import datetime, timezone

        try:
            date = str((read_fragment(path).provenance or {}).get("date") or "")
        except ConfigError:
            date = ""
        if not date:
            date = datetime.fromtimestamp(path.stat().st_mtime, timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        stamp = "".join(c if c.isalnum() or c in "-T" else "-" for c in date).strip("-")
        target = self.dir / HISTORY_DIR / f"{path.stem}-{stamp}{path.suffix}"
        n = 2
        while target.exists():
            target = self.dir / HISTORY_DIR / f"{path.stem}-{stamp}-{n}{path.suffix}"
            n += 1
        return target


def cells_dir() -> Path:
    """Where cell profiles live: ``$REMP_ROBOT_CELLS``, else ``cells/`` in the working directory."""
    return Path(os.environ.get(CELLS_DIR_ENV) or CELLS_DIR_DEFAULT)


def cell_profile(name: str, *, must_exist: bool = True) -> CellProfile:
    """The profile ``name`` (a folder under :func:`cells_dir`); a name that is a path
    (``./lab``, ``/data/cells/lab``) is that folder."""
    if not name or name in (".", ".."):
        raise ConfigError(f"--cell {name!r}: give a cell profile's name")
    path = Path(name)
    folder = path if (path.is_absolute() or len(path.parts) > 1) else cells_dir() / name
    profile = CellProfile(folder.name, folder)
    if must_exist and not profile.exists():
        raise ConfigError(f"no cell profile {name!r} (looked for the folder {folder}/; make one with "
                          f"`remp-robot calibrate hand-eye --cell {name}` or `remp-robot emulate serve --cell-out "
                          f"{name} ...`, or point ${CELLS_DIR_ENV} at the folder of profiles)")
    return profile


@dataclass(frozen=True)
class LoadedConfig:
    """A merged config with the layer each key came from."""

    config: Config
    sources: dict[str, str]
    fragments: tuple[Fragment, ...] = ()
    cell: CellProfile | None = None

    def relabel(self, old: str, new: str) -> "LoadedConfig":
        """The same config with the layer ``old`` named ``new`` (a temporary file by what it holds)."""
        from dataclasses import replace

        return replace(self, sources={k: new if v == old else v for k, v in self.sources.items()})

    def provenance(self) -> dict[str, dict]:
        """Each layer's ``provenance`` block, by its file."""
        return {f.source: f.provenance for f in self.fragments if f.provenance}

    def calibrations(self) -> dict[str, dict]:
        """The cell profile's calibrations that are in use: kind -> provenance (``file`` added)."""
        if self.cell is None:
            return {}
        out = {}
        for kind, key in CALIBRATION_KEYS.items():
            path = str(self.cell.calibration_file(kind))
            if self.sources.get(key) != path:  # absent, or overridden by a later layer
                continue
            prov = next((f.provenance for f in self.fragments if f.source == path), None)
            out[kind] = {**(prov or {}), "file": path}
        return out


def compose(files: Sequence[str | Path] | str | Path | None = (), overrides: Sequence[str] = (), *,
            cell: str | CellProfile | None = None, base: Config | None = None,
            base_label: str = DEFAULTS) -> LoadedConfig:
    """The one way a config is made: the defaults (or ``base``, e.g. a recorded session's
    config), then the cell profile's files, then each ``--config`` file in order, then the
    ``section.key=value`` overrides, merged key by key (a later layer changes only the keys
    it names).  Unknown keys are errors naming the layer that has them."""
    if files is None:
        files = ()
    elif isinstance(files, (str, Path)):
        files = (files,)
    profile = cell_profile(cell) if isinstance(cell, str) else cell
    layers: list[Fragment] = []
    if profile is not None:
        layers += [read_fragment(p) for p in profile.files()]
    layers += [read_fragment(p) for p in files]
    layers += [Fragment(SET, _parse_set(item)) for item in overrides]
    data: dict = base.model_dump(mode="json") if base is not None else {}
    sources: dict[str, str] = {}
    for layer in layers:
        data = _merge(data, layer.data)
        for key in _leaves(layer.data):
            for old in [k for k in sources if k.startswith(key + ".")]:  # a whole section replaced
                del sources[old]
            sources[key] = layer.source
    cfg = _validated(data, sources)
    full = {k: sources.get(k) or _inherited(k, sources) or base_label for k in _leaves(cfg.model_dump(mode="json"))}
    for key in sources:  # legacy keys (moved into planning) keep their own line, and name the new key's layer
        full.setdefault(key, sources[key])
        section, _, name = key.partition(".")
        new = LEGACY_PLANNING_KEYS.get(section, {}).get(name)
        if new is not None and full.get(f"planning.{new}") == base_label:
            full[f"planning.{new}"] = sources[key]
    return LoadedConfig(cfg, full, tuple(layers), profile)


def _inherited(key: str, sources: dict[str, str]) -> str | None:
    """The layer that set a section holding ``key`` as one value (``cell: {...}`` from --set)."""
    parts = key.split(".")
    for i in range(len(parts) - 1, 0, -1):
        src = sources.get(".".join(parts[:i]))
        if src is not None:
            return src
    return None


def load_config(path: Sequence[str | Path] | str | Path | None = None, overrides: Sequence[str] = (),
                base: Config | None = None, cell: str | CellProfile | None = None) -> Config:
    """:func:`compose`'s config: the defaults (or ``base``), the cell profile, the YAML
    file(s) at ``path`` in order, then ``section.key=value`` overrides."""
    return compose(path, overrides, cell=cell, base=base).config


def with_overrides(cfg: Config, overrides: dict) -> Config:
    """A copy of ``cfg`` with nested ``overrides`` applied (validated)."""
    return _validated(_merge(cfg.model_dump(), overrides))


def _validated(data: dict, sources: dict[str, str] | None = None) -> Config:
    try:
        return Config.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        key = ".".join(map(str, err["loc"]))
        src = (sources or {}).get(key) or _inherited(key, sources or {})
        if src is None and sources:  # a value set as a section (``--set cell={...}``)
            src = next((s for k, s in sources.items() if key.startswith(k + ".") or k.startswith(key + ".")), None)
        where = f"{src}: " if src and src != SET else ("--set: " if src == SET else "")
        raise ConfigError(f"{where}config key {key!r}: {err['msg']}") from None
