import numpy as np

from remp_robot.config import PushPathConfig
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.planning.pushpath import PushPathPlanner
from tests.conftest import make_scene, obj, rect


def planner_for(scene, **cfg):
    model = CollisionModel(scene, Rules.planner(0.004))
    return model, PushPathPlanner(model, PushPathConfig(**cfg))


def test_push_must_go_around_an_obstacle(wall_scene):
    model, pp = planner_for(wall_scene)
    state = wall_scene.start_state
    goal = wall_scene.goal_state[0]
    assert not pp.straight_valid(state, 0, state[0], goal)
    res = pp.plan(state, 0, goal, time_s=3.0, seed=3)  # ample on a loaded machine
    assert res.ok and res.how in ("rrtconnect", "optimised")
    path = res.path
    assert np.allclose(path[0], state[0]) and np.allclose(path[-1], goal)
    assert len(path) > 2
    # every pose, checked every 2 mm / 0.5 deg, keeps the margin and stays on the table
    assert model.path_valid(state, 0, path)
    assert CollisionModel(wall_scene, Rules.formats()).path_valid(state, 0, path)
    # it really goes around: above the wall's top end (y > 0.40)
    assert path[:, 1].max() > 0.40


def test_straight_push_needs_no_search():
    scene = make_scene(obj("a", rect(0.1, 0.1), [0.2, 0.2, 0], [0.5, 0.3, 1.0], "push"))
    _, pp = planner_for(scene)
    res = pp.plan(scene.start_state, 0, scene.goal_state[0], 0.3, seed=1)
    assert res.how == "straight" and len(res.path) == 2
    assert pp.ompl_calls == 0


def test_unsolvable_push_returns_no_path_within_its_bound():
    # the box is walled in on all sides by a ring of objects
    walls = [
        obj("n", rect(0.30, 0.04), [0.39, 0.40, 0], [0.39, 0.40, 0]),
        obj("s", rect(0.30, 0.04), [0.39, 0.12, 0], [0.39, 0.12, 0]),
        obj("w", rect(0.04, 0.24), [0.26, 0.26, 0], [0.26, 0.26, 0]),
        obj("e", rect(0.04, 0.24), [0.52, 0.26, 0], [0.52, 0.26, 0]),
    ]
    scene = make_scene(obj("box", rect(0.08, 0.08), [0.39, 0.26, 0], [0.68, 0.26, 0], "push"), *walls)
    _, pp = planner_for(scene)
    res = pp.plan(scene.start_state, 0, scene.goal_state[0], time_s=0.3, seed=5)
    assert not res.ok and res.how == "unreachable"  # proved by the configuration-space map


def test_invalid_goal_is_rejected_without_search(wall_scene):
    _, pp = planner_for(wall_scene)
    res = pp.plan(wall_scene.start_state, 0, wall_scene.start_state[1], 0.3, seed=1)
    assert not res.ok and pp.ompl_calls == 0


def test_same_seed_same_path(wall_scene):
    _, pp = planner_for(wall_scene)
    state, goal = wall_scene.start_state, wall_scene.goal_state[0]
    a = pp.plan(state, 0, goal, 1.0, seed=11).path
    b = pp.plan(state, 0, goal, 1.0, seed=11).path
    assert np.array_equal(a, b)


def test_refined_path_is_valid_and_not_longer(wall_scene):
    model, pp = planner_for(wall_scene, execute_time_s=0.3)
    state, goal = wall_scene.start_state, wall_scene.goal_state[0]
    rough = pp.plan(state, 0, goal, 1.0, seed=2)
    fine = pp.plan(state, 0, goal, 1.0, seed=2, refine=True)
    assert fine.ok and model.path_valid(state, 0, fine.path)
    length = lambda p: np.hypot(*np.diff(p[:, :2], axis=0).T).sum()  # noqa: E731
    assert length(fine.path) <= length(rough.path) + 0.05


def test_straight_checks_in_a_batch_answer_as_one_by_one():
    # a paper case's start (six objects, two of them push objects among the others):
    # random targets, valid and not, short and long, with and without a cached map
    from remp_robot.geometry.scene_rules import load_scene
    from tests.conftest import DATA
    scene = load_scene(DATA / "paper40-4.1.json")
    model, pp = planner_for(scene)
    state = scene.start_state
    polys = model.polygons(state)
    rng = np.random.default_rng(5)
    for i in range(scene.n):
        targets = np.column_stack([rng.uniform(0, 0.78, 40), rng.uniform(0, 0.52, 40), rng.uniform(-3, 3, 40)])
        targets[:5] = state[i] + rng.normal(0, 0.02, (5, 3))  # short ones too
        for with_map in (False, True):
            if with_map:
                pp.maps.get(state, i, polys)
            one = np.array([pp.straight_valid(state, i, state[i], t, polys) for t in targets])
            many = pp.straight_valid_many(state, i, state[i], targets, polys)
            assert many.dtype == bool and many.tolist() == one.tolist()
        assert one.any()  # the case tested something that passes
    assert pp.straight_valid_many(state, 0, state[0], np.zeros((0, 3)), polys).shape == (0,)


def test_a_push_never_ends_within_the_end_clearance_of_a_neighbour_off_its_goal():
    """The case sets the push's goal 1 mm from where a pick object starts (the planner margin
    shrinks to 0.9 mm for the pair): pushed there while the neighbour still stands, the box
    would slide against it whenever perception's outlines are 1.5 mm off.  Once the
    neighbour is at its goal the push may end there."""
    scene = make_scene(obj("a", rect(0.1, 0.1), [0.2, 0.2, 0], [0.5, 0.2, 0], "push"),
                       obj("b", rect(0.1, 0.1), [0.601, 0.2, 0], [0.6, 0.42, 0]))
    model, pp = planner_for(scene)
    assert model.pair_margin[0, 1] < 0.0015
    state, goal = scene.start_state, scene.goal_state[0]
    assert model.pose_valid(state, 0, goal)  # the margin alone allows it
    assert not pp.straight_valid(state, 0, state[0], goal)
    res = pp.plan(state, 0, goal, time_s=0.3, seed=1)
    assert not res.ok and res.how == "crowded_end" and pp.ompl_calls == 0
    moved = state.copy()
    moved[1] = scene.goal_state[1]
    assert pp.plan(moved, 0, goal, time_s=0.3, seed=1).how == "straight"
    # with no end clearance the old answer comes back
    _, loose = planner_for(scene, end_clearance_m=0.0)
    assert loose.plan(state, 0, goal, time_s=0.3, seed=1).how == "straight"


def test_a_push_may_end_at_its_goal_beside_a_neighbour_at_its_goal():
    """Goals 1 mm apart are the arrangement's own gap: with both there the push stands, but a
    push to another pose that close to the neighbour does not."""
    scene = make_scene(obj("a", rect(0.1, 0.1), [0.2, 0.2, 0], [0.5, 0.2, 0], "push"),
                       obj("b", rect(0.1, 0.1), [0.6, 0.42, 0], [0.601, 0.2, 0]))
    model, pp = planner_for(scene)
    state = scene.start_state.copy()
    state[1] = scene.goal_state[1]
    assert pp.plan(state, 0, scene.goal_state[0], time_s=0.3, seed=1).ok
    beside = np.array([0.5, 0.21, 0.0])  # 1 mm from b too, but not a's goal
    assert model.pose_valid(state, 0, beside)
    assert not pp.ends_clear(state, 0, beside)[0]


def test_nothing_is_placed_beside_a_push_object_that_has_still_to_be_pushed_away():
    """The pick object's goal lies 1 mm from where the push object starts: placed there
    first, it would stand against the box that is then pushed off beside it (the r.5.2
    loop once dragged it so).  Placed once the box is at its goal, it is fine."""
    from remp_robot.config import Config
    from remp_robot.planning.context import PlanningContext

    scene = make_scene(obj("a", rect(0.1, 0.1), [0.2, 0.2, 0], [0.45, 0.35, 0], "push"),
                       obj("b", rect(0.1, 0.1), [0.6, 0.42, 0], [0.301, 0.2, 0]))
    ctx = PlanningContext(scene, Config())
    state = scene.start_state
    assert ctx.model.pose_valid(state, 1, scene.goal_state[1])  # the margin alone allows it
    assert ctx.make_action(state, 1, scene.goal_state[1], 0, 0.0) is None
    moved = state.copy()
    moved[0] = scene.goal_state[0]
    assert ctx.make_action(moved, 1, scene.goal_state[1], 0, 0.0) is not None


def test_surely_valid_cells_change_no_answer_of_a_push_query(wall_scene, monkeypatch):
    """The map's surely valid cells answer checks the exact checker would answer the same:
    the same path from the same seed, with the same count of checks, fewer of them exact."""
    from remp_robot.planning import cspace

    def query():
        _, pp = planner_for(wall_scene)
        state = wall_scene.start_state
        pp.maps.get(state, 0)  # the map is there from the start, as after a failed first try
        res = pp.plan(state, 0, wall_scene.goal_state[0], time_s=3.0, seed=3)
        return res, pp

    with_sure, pp_sure = query()
    monkeypatch.setattr(cspace.ObjectMap, "surely_valid", lambda self, x, y, t: False)
    exact, pp_exact = query()
    assert with_sure.ok and np.array_equal(with_sure.path, exact.path)
    assert pp_sure.checks == pp_exact.checks and pp_sure.sure_checks > 0 == pp_exact.sure_checks


def test_a_push_leaves_a_tight_neighbour_before_it_travels():
    from tests.geometry.test_collision import _slide_scene
    import shapely
    from remp_robot.geometry.footprint import place_polygons
    from remp_robot.model.pose import interpolate_path

    scene, model = _slide_scene()
    pp = PushPathPlanner(model, PushPathConfig())
    state = scene.start_state
    res = pp.plan(state, 0, scene.goal_state[0], time_s=3.0, seed=2)
    assert res.ok and res.how != "straight"  # the straight slide passes b at 1 mm
    poses = interpolate_path(res.path, 0.002, np.radians(0.5))
    gap = shapely.distance(place_polygons(scene.objects[0].polygon, poses), model.polygons(state)[1])
    away = model.pass_floor(0, poses, res.path[0], res.path[-1]) > 0
    assert away.any() and gap[away].min() >= 0.004 - 1e-9
