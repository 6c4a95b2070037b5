"""Buffer poses from the free space, and their use for corridor clearing."""
import numpy as np
import shapely

from remp_robot.config import Config, load_config
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import place_polygons
from remp_robot.geometry.plan_check import check_plan
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.buffers import FreeSpace
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.parallel import JobPool
from remp_robot.planning.pmmr.search import Search
from tests.conftest import make_scene, obj, rect


def corridor_scene():
    """A push box must cross a corridor between two blocks; a push blocker sits in it.

    The blocker is at its goal, so nothing moves it "toward its goal", and near it there
    is only the corridor: it must be parked outside and come back."""
    return make_scene(
        obj("box", rect(0.08, 0.08), [0.07, 0.26, 0.0], [0.71, 0.26, 0.0], "push"),
        obj("blk", rect(0.08, 0.08), [0.40, 0.26, 0.0], [0.40, 0.26, 0.0], "push"),
        obj("top", rect(0.38, 0.20), [0.40, 0.415, 0.0], [0.40, 0.415, 0.0], "push"),
        obj("bot", rect(0.38, 0.20), [0.40, 0.105, 0.0], [0.40, 0.105, 0.0], "push"),
        obj("p1", rect(0.06, 0.06), [0.70, 0.45, 0.0], [0.70, 0.45, 0.0]),
    )


def crowded_scene():
    """Small objects everywhere but in the table's right third."""
    objs = [obj(f"o{k}", rect(0.07, 0.07), [0.06 + 0.09 * (k % 5), 0.06 + 0.1 * (k // 5), 0.0],
                [0.06 + 0.09 * (k % 5), 0.06 + 0.1 * (k // 5), 0.0]) for k in range(25)]
    return make_scene(*objs)


def test_buffer_poses_are_valid_and_in_the_largest_free_region():
    scene = crowded_scene()
    model = CollisionModel(scene, Rules.planner(0.004))
    free = FreeSpace(model)
    poses = free.buffer_poses(scene.start_state, 0, count=5)
    assert len(poses) >= 3
    assert model.valid_poses(scene.start_state, 0, poses).all()
    assert (poses[:, 0] > 0.45).all()  # the empty right part of the table
    # keeping a region clear moves them out of it
    avoid = shapely.box(0.45, 0.0, 0.78, 0.30)
    poses = free.buffer_poses(scene.start_state, 0, avoid=[avoid], count=5)
    assert len(poses) >= 1
    assert not shapely.intersects(avoid, place_polygons(model.local[0], poses)).any()


def test_goals_are_kept_clear_when_possible():
    scene = crowded_scene()
    model = CollisionModel(scene, Rules.planner(0.004))
    goal = shapely.box(0.50, 0.05, 0.75, 0.47)  # most of the free part
    poses = FreeSpace(model).buffer_poses(scene.start_state, 0, goals_to_keep=[goal], count=5)
    assert len(poses) >= 1
    assert not shapely.intersects(goal, place_polygons(model.local[0], poses)).any()


def test_pmmr_targets_include_parking_the_corridor_blocker():
    scene = corridor_scene()
    ctx = PlanningContext(scene, Config())
    with JobPool(scene, Config(), 1) as pool:
        search = Search(ctx, pool, np.random.default_rng(0), scene.start_state)
        clearing = search._clearing(search.root, ctx.model.polygons(scene.start_state))
    assert clearing and all(scene.ids[i] == "blk" for i, _ in clearing)
    corridor = ctx.swept(0, np.array([scene.start_state[0], scene.goal_state[0]]))
    for _, pose in clearing:
        assert ctx.model.pose_valid(scene.start_state, 1, pose)
        assert not shapely.intersects(corridor, place_polygons(ctx.model.local[1], pose[None])[0])


def test_hbfs_clears_the_corridor_and_solves():
    scene = corridor_scene()
    cfg = load_config(None, ["push_path.search_time_s=1.0"])
    plan = plan_scene(scene, "hbfs", cfg, PlanOptions(seed=0, workers=1, time_limit_s=120))
    assert plan.solved
    assert check_plan(scene, plan).valid
    moved = [a.object_id for a in plan.actions]
    assert moved.count("blk") >= 2  # parked and brought back


def test_pmmr_without_warm_start_parks_the_blocker_and_solves():
    scene = corridor_scene()
    cfg = load_config(None, ["push_path.search_time_s=1.0", "pmmr.warm_start=none", "pmmr.ordered_start=false"])
    plan = plan_scene(scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=5.0, time_limit_s=200))
    assert plan.solved and check_plan(scene, plan).valid
    assert [a.object_id for a in plan.actions].count("blk") >= 2
