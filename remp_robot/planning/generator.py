"""Random rearrangement cases like the paper's, feasible by construction.

A case is made backwards: first a valid *goal* state is drawn (random shapes placed
without overlap on the 0.78 × 0.52 m table), then the *start* state is produced by
applying random valid actions to the goal state: pick-n-place objects are lifted to
free poses, push-only objects are dragged along paths found by
:class:`~remp_robot.planning.pushpath.PushPathPlanner`.  Every action is reversible
(a place pose that was free stays free; a push path may be walked back), so the
reversed sequence is a solution: the *witness* plan, written next to the case.

Moves are biased to land on other objects' goal footprints, preferring footprints
whose owner would then have to wait on the mover (closing a dependency cycle), so
that cases need thought.  A case is kept when

* every object ends *away* from its goal: its start and goal footprints have
  IoU <= ``away_iou`` (0.5 by default; the format's at-goal rule is IoU >= 0.99), and
* it is *non-trivial*: its dependency graph (see :mod:`.lower_bound`) has a cycle,
  i.e. the action lower bound exceeds the number of objects, **or** it has at least
  ``ceil(n / 2)`` edges (goal footprints overlapping other objects' starts).

Otherwise the construction is retried from a fresh goal state.

All states of the construction keep ``clearance_m`` between every pair of objects (on
top of the format's rules), so cases are not touching-tight and the witness is valid
with room to spare after the 1e-6 rounding of written files.

Everything random is drawn from one :class:`numpy.random.Generator`; the generator of
case ``k`` of size ``n`` is seeded from ``(seed, n, k)``, so a case does not depend on
which other cases were generated.

Push moves are straight segments, or two segments through a random waypoint, each
checked densely (the format's 2 mm / 0.5° steps, with the clearance) by
:meth:`PushPathPlanner.straight_valid`.  OMPL's searches are bounded by wall-clock
time, so whether they find a path depends on machine load, and so would the case;
``GeneratorConfig.ompl_pushes`` turns them on as a last resort for hard pushes, at
the price of that determinism.
"""
from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.ops import polylabel

from remp_robot.config import PushPathConfig, RobotTimeConfig
from remp_robot.geometry.collision import OVERLAP_TOL_M2, CollisionModel, Rules
from remp_robot.geometry.footprint import iou, place_polygons
from remp_robot.model.io import plan_to_dict, read_plan, scene_to_dict, write_json
from remp_robot.model.plan import Action, Plan
from remp_robot.model.pose import wrap_angle
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.planning.costs import RobotTimeModel
from remp_robot.planning.buffers import FreeSpace
from remp_robot.planning.lower_bound import DependencyGraph, dependency_graph
from remp_robot.planning.pushpath import PushPathPlanner

log = logging.getLogger(__name__)

# The 20 distinct colours of Sasha Trubetskoy's list (the paper's figures use them).
PALETTE = (
    "#e6194b", "#3cb44b", "#ffe119", "#4363d8", "#f58231", "#911eb4", "#46f0f0",
    "#f032e6", "#bcf60c", "#fabebe", "#008080", "#e6beff", "#9a6324", "#fffac8",
    "#800000", "#aaffc3", "#808000", "#ffd8b1", "#000075", "#808080",
)
SHAPES = ("rectangle", "convex", "L", "T", "U")


class GenerationError(RuntimeError):
    """No acceptable case was found within the configured number of attempts."""


@dataclass(frozen=True)
class GeneratorConfig:
    """Knobs of the case generator (defaults: cases like the paper's 4–8 object ones)."""

    width_m: float = 0.78
    depth_m: float = 0.52
    side_min_m: float = 0.05  # bounding-box sides of a shape ...
    side_max_m: float = 0.25  # ... before scaling to the coverage target
    max_aspect: float = 4.0
    coverage: tuple[float, float] = (0.15, 0.30)  # total footprint area / table area
    height_m: tuple[float, float] = (0.02, 0.06)
    push_fraction: float = 1.0 / 3.0
    shape_weights: tuple[float, ...] = (0.4, 0.25, 0.12, 0.11, 0.12)  # order of SHAPES
    clearance_m: float = 0.003
    away_iou: float = 0.5
    candidates: int = 64  # target poses drawn per move
    greedy: float = 0.7  # chance that a move takes the best-scoring target (else random)
    push_targets: int = 6  # best targets tried with a two-segment push when no straight one is free
    waypoints: int = 8  # waypoints tried per target
    ompl_pushes: bool = False  # also ask OMPL (breaks determinism under load, see module doc)
    push_time_s: float = 0.3
    cycle_chance: float = 0.6  # chance that a case keeps scrambling until it has a cycle
    max_moves_factor: int = 3  # at most factor * n moves per attempt
    attempts: int = 30
    place_tries: int = 400  # random poses tried per object when drawing the goal state


@dataclass(frozen=True)
class GeneratedCase:
    scene: Scene
    witness: Plan  # the reversed construction: a valid solution of ``scene``
    graph: DependencyGraph
    attempts: int
    time_s: float


# ----------------------------------------------------------------------- shapes
def _rectangle(rng: np.random.Generator, w: float, h: float) -> np.ndarray:
    return np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)


def _convex(rng: np.random.Generator, w: float, h: float) -> np.ndarray:
    k = int(rng.integers(5, 11))
    ang = np.sort(rng.uniform(0, 2 * math.pi, k))
    rad = rng.uniform(0.8, 1.0, k)
    pts = np.column_stack([0.5 * w * rad * np.cos(ang), 0.5 * h * rad * np.sin(ang)])
    hull = shapely.MultiPoint(pts).convex_hull
    return np.asarray(hull.exterior.coords)[:-1]


def _arm(rng: np.random.Generator, side: float, lo: float, hi: float) -> float:
    """A concave shape's bar thickness: a fraction of ``side``, but 2.5 cm where it can be."""
    return min(max(rng.uniform(lo, hi) * side, 0.025), 0.7 * side)


def _l_shape(rng: np.random.Generator, w: float, h: float) -> np.ndarray:
    a, b = _arm(rng, w, 0.35, 0.6), _arm(rng, h, 0.35, 0.6)
    return np.array([[0, 0], [w, 0], [w, b], [a, b], [a, h], [0, h]], dtype=float)


def _t_shape(rng: np.random.Generator, w: float, h: float) -> np.ndarray:
    bar = _arm(rng, h, 0.3, 0.5)
    stem = _arm(rng, w, 0.3, 0.5)
    x0, x1 = 0.5 * (w - stem), 0.5 * (w + stem)
    return np.array([[x0, 0], [x1, 0], [x1, h - bar], [w, h - bar], [w, h], [0, h], [0, h - bar], [x0, h - bar]],
                    dtype=float)


def _u_shape(rng: np.random.Generator, w: float, h: float) -> np.ndarray:
    base = _arm(rng, h, 0.35, 0.55)
    arm = min(_arm(rng, w, 0.25, 0.35), 0.35 * w)  # leave a notch between the arms
    return np.array([[0, 0], [w, 0], [w, h], [w - arm, h], [w - arm, base], [arm, base], [arm, h], [0, h]],
                    dtype=float)


_MAKERS: dict[str, Callable[[np.random.Generator, float, float], np.ndarray]] = {
    "rectangle": _rectangle, "convex": _convex, "L": _l_shape, "T": _t_shape, "U": _u_shape,
}


def _centred(pts: np.ndarray) -> np.ndarray:
    """Shift a polygon so that its frame's origin (the suction point) lies well inside it.

    The centroid when it is at least 1 cm inside (or the polygon is convex); otherwise
    the pole of inaccessibility (a concave shape's centroid may lie in a notch).
    """
    poly = shapely.Polygon(pts)
    c = poly.centroid
    convex = abs(poly.convex_hull.area - poly.area) < 1e-12
    if not poly.contains(c) or (not convex and poly.exterior.distance(c) < 0.01):
        c = polylabel(poly, tolerance=1e-4)
    out = pts - np.array([c.x, c.y])
    if not shapely.Polygon(out).exterior.is_ccw:
        out = out[::-1]
    return np.round(out, 6)


def random_shapes(rng: np.random.Generator, n: int, cfg: GeneratorConfig) -> list[tuple[str, np.ndarray]]:
    """``n`` (kind, polygon) pairs, scaled so that their total area meets a coverage target."""
    weights = np.asarray(cfg.shape_weights, dtype=float)
    kinds = rng.choice(len(SHAPES), size=n, p=weights / weights.sum())
    raw = []
    for k in kinds:
        w = rng.uniform(cfg.side_min_m, cfg.side_max_m)
        h = float(np.clip(rng.uniform(cfg.side_min_m, cfg.side_max_m), w / cfg.max_aspect, w * cfg.max_aspect))
        raw.append((SHAPES[k], _MAKERS[SHAPES[k]](rng, w, h)))
    target = rng.uniform(*cfg.coverage) * cfg.width_m * cfg.depth_m
    total = sum(shapely.Polygon(p).area for _, p in raw)
    # Shrink (never grow) to the target, but no shape's short side below 4 cm.
    short = min(float(np.ptp(p, axis=0).min()) for _, p in raw)
    scale = min(1.0, math.sqrt(target / total))
    scale = max(scale, min(1.0, 0.04 / short))
    return [(kind, _centred(p * scale)) for kind, p in raw]


# ----------------------------------------------------------------------- model
class _UniformClearanceModel(CollisionModel):
    """A collision model in which every pair keeps the full clearance.

    :class:`CollisionModel` shrinks pair margins to what a case's start and goal allow;
    while a case is being made its start is not known yet, so the generator imposes
    the clearance on every state it visits instead.
    """

    def __init__(self, scene: Scene, clearance_m: float):
        super().__init__(scene, Rules(margin_m=clearance_m, contain_tol_m=0.0))
        self.pair_margin = np.full((scene.n, scene.n), float(clearance_m))
        np.fill_diagonal(self.pair_margin, 0.0)


def _scene(name: str, cfg: GeneratorConfig, specs: list[dict], start: np.ndarray, goal: np.ndarray,
           extra: dict | None = None) -> Scene:
    objs = tuple(
        ObjectSpec(s["id"], s["polygon"], s["height"], s["primitive"], np.array(start[i], dtype=float),
                   np.array(goal[i], dtype=float), s["color"], None, None, {})
        for i, s in enumerate(specs)
    )
    return Scene(name, Workspace(cfg.width_m, cfg.depth_m), objs, dict(extra or {}))


def _object_specs(rng: np.random.Generator, n: int, cfg: GeneratorConfig) -> list[dict]:
    shapes = random_shapes(rng, n, cfg)
    n_push = int(round(cfg.push_fraction * n))
    pushed = set(rng.choice(n, size=n_push, replace=False).tolist()) if n_push else set()
    colors = rng.permutation(len(PALETTE))
    return [
        {
            "id": f"o{i}",
            "polygon": poly,
            "kind": kind,
            "height": round(float(rng.uniform(*cfg.height_m)), 3),
            "primitive": Primitive.PUSH if i in pushed else Primitive.PICK_PLACE,
            "color": PALETTE[int(colors[i % len(PALETTE)])],
        }
        for i, (kind, poly) in enumerate(shapes)
    ]


def _draw_goal(rng: np.random.Generator, name: str, specs: list[dict], cfg: GeneratorConfig) -> np.ndarray | None:
    """A goal state: objects placed one by one (largest first) at random free poses."""
    n = len(specs)
    dummy = np.zeros((n, 3))
    model = _UniformClearanceModel(_scene(name, cfg, specs, dummy, dummy), cfg.clearance_m)
    order = np.argsort([-shapely.Polygon(s["polygon"]).area for s in specs])
    state = np.zeros((n, 3))
    placed: list[int] = []
    for i in order:
        i = int(i)
        poses = np.column_stack([
            rng.uniform(0, cfg.width_m, cfg.place_tries),
            rng.uniform(0, cfg.depth_m, cfg.place_tries),
            rng.uniform(-math.pi, math.pi, cfg.place_tries),
        ])
        ok = model.valid_poses(state, i, poses, others=placed)
        if not ok.any():  # dense: scan a shuffled grid of poses before giving up
            pose = _scan_for_pose(rng, model, state, i, placed, cfg)
            if pose is None:
                return None
            state[i] = pose
        else:
            state[i] = poses[int(np.argmax(ok))]
        placed.append(i)
    return np.round(state, 6)


def _scan_for_pose(rng: np.random.Generator, model, state: np.ndarray, i: int, placed: list[int],
                   cfg: GeneratorConfig, step_m: float = 0.01, headings: int = 12, chunk: int = 4000):
    """A valid pose for ``i`` from a shuffled grid (1 cm, 12 headings), or ``None``."""
    xs = np.arange(step_m / 2, cfg.width_m, step_m)
    ys = np.arange(step_m / 2, cfg.depth_m, step_m)
    ts = rng.uniform(-math.pi, math.pi) + np.arange(headings) * (2 * math.pi / headings)
    gx, gy, gt = np.meshgrid(xs, ys, ts, indexing="ij")
    poses = np.column_stack([gx.ravel(), gy.ravel(), gt.ravel()])[rng.permutation(gx.size)]
    for k in range(0, len(poses), chunk):
        part = poses[k:k + chunk]
        ok = model.valid_poses(state, i, part, others=placed)
        if ok.any():
            return part[int(np.argmax(ok))]
    return None


# ----------------------------------------------------------------------- scrambling
@dataclass
class _Construction:
    """The mutable state of one scramble: current poses and the actions so far."""

    model: CollisionModel
    pusher: PushPathPlanner
    goal_polys: np.ndarray
    state: np.ndarray
    actions: list[Action]


def _away(c: _Construction, i: int, poses: np.ndarray, cfg: GeneratorConfig) -> np.ndarray:
    polys = place_polygons(c.model.local[i], poses)
    return iou(polys, c.goal_polys[i]) <= cfg.away_iou


def _reach_from(c: _Construction, i: int) -> set[int]:
    """Objects reachable from ``i`` in the current dependency graph, not through ``i``."""
    cur = c.model.polygons(c.state)
    over = shapely.area(shapely.intersection(c.goal_polys[:, None], cur[None, :])) > OVERLAP_TOL_M2
    np.fill_diagonal(over, False)
    seen, todo = set(), [i]
    while todo:
        a = todo.pop()
        for b in np.nonzero(over[a])[0]:
            b = int(b)
            if b != i and b not in seen:
                seen.add(b)
                todo.append(b)
    return seen


def _candidates(rng: np.random.Generator, c: _Construction, i: int, cfg: GeneratorConfig) -> np.ndarray:
    k = cfg.candidates
    n = c.model.n
    others = [j for j in range(n) if j != i]
    k_goal = k // 2 if others else 0
    goal = c.model.scene.goal_state
    js = rng.choice(others, size=k_goal) if k_goal else np.zeros(0, dtype=int)
    near = goal[js, :2] + rng.normal(0, 1, (k_goal, 2)) * (0.5 * c.model.radius[js])[:, None]
    xy = np.vstack([near, np.column_stack([rng.uniform(0, cfg.width_m, k - k_goal),
                                           rng.uniform(0, cfg.depth_m, k - k_goal)])])
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, k)])


def _score(rng: np.random.Generator, c: _Construction, i: int, poses: np.ndarray) -> np.ndarray:
    """Higher for targets over other goals, much higher when that closes a dependency cycle."""
    cand = place_polygons(c.model.local[i], poses)
    over = shapely.area(shapely.intersection(cand[:, None], c.goal_polys[None, :])) > OVERLAP_TOL_M2
    over[:, i] = False
    reach = sorted(_reach_from(c, i))
    closing = over[:, reach].sum(axis=1) if reach else 0
    return over.sum(axis=1) + 3.0 * closing + rng.uniform(0, 0.5, len(poses))


def _move(rng: np.random.Generator, c: _Construction, i: int, cfg: GeneratorConfig) -> bool:
    """Move object ``i`` to a random valid pose away from its goal; False if none was found."""
    poses = _candidates(rng, c, i, cfg)
    ok = c.model.valid_poses(c.state, i, poses)
    ok &= _away(c, i, poses, cfg)
    poses = poses[ok]
    if len(poses) == 0:  # dense: the centres of the largest free regions (deterministic)
        poses = FreeSpace(c.model).buffer_poses(c.state, i, count=8)
        poses = poses[_away(c, i, poses, cfg)] if len(poses) else poses
    if len(poses) == 0:
        return False
    if rng.random() < cfg.greedy:
        order = np.argsort(-_score(rng, c, i, poses), kind="stable")
    else:
        order = rng.permutation(len(poses))
    poses = poses[order]
    obj = c.model.scene.objects[i]
    start = c.state[i].copy()
    if obj.primitive is Primitive.PICK_PLACE:
        path = np.array([start, poses[0]])  # only the place pose must be free
    else:
        path = _push_path(rng, c, i, start, poses, cfg)
    if path is None:
        return False
    c.actions.append(Action(obj.id, obj.primitive, path))
    c.state = c.state.copy()
    c.state[i] = path[-1]
    c.state[i, 2] = float(wrap_angle(path[-1, 2]))
    return True


def _push_path(rng: np.random.Generator, c: _Construction, i: int, start: np.ndarray, targets: np.ndarray,
               cfg: GeneratorConfig) -> np.ndarray | None:
    """A valid push from ``start`` to one of ``targets`` (tried in order), or ``None``."""
    polys = c.model.polygons(c.state)

    def free(a: np.ndarray, b: np.ndarray) -> bool:
        return c.pusher.straight_valid(c.state, i, a, b, polys)

    for p in targets:
        if free(start, p):
            return np.array([start, p])
    for p in targets[: cfg.push_targets]:
        mid = 0.5 * (start[:2] + p[:2])
        k = cfg.waypoints
        xy = np.vstack([mid + rng.normal(0, 0.1, (k // 2, 2)),
                        np.column_stack([rng.uniform(0, cfg.width_m, k - k // 2),
                                         rng.uniform(0, cfg.depth_m, k - k // 2)])])
        th = start[2] + 0.5 * float(wrap_angle(p[2] - start[2])) + rng.normal(0, 0.3, k)
        ways = np.column_stack([xy, th])
        ok = c.model.valid_poses(c.state, i, ways, polys=polys)
        for w in ways[ok]:
            if free(start, w) and free(w, p):
                return np.array([start, w, p])
    if cfg.ompl_pushes:
        for p in targets[:2]:
            res = c.pusher.plan(c.state, i, p, cfg.push_time_s, int(rng.integers(2**31 - 1)))
            if res.ok:
                return res.path
    return None


def _witness(scene: Scene, actions: list[Action]) -> Plan:
    back = [Action(a.object_id, a.primitive, a.path[::-1].copy()) for a in reversed(actions)]
    robot = RobotTimeModel(scene, RobotTimeConfig()).plan_time(back)
    return Plan(scene.name, "generator-witness", True, back, 0.0, robot)


def nontrivial(graph: DependencyGraph, n: int) -> bool:
    """The module's acceptance rule: a dependency cycle, or at least ceil(n/2) edges."""
    return graph.has_cycle or len(graph.edges) >= math.ceil(n / 2)


def generate_case(n: int, rng: np.random.Generator, name: str,
                  cfg: GeneratorConfig = GeneratorConfig()) -> GeneratedCase:
    """One feasible, non-trivial case of ``n`` objects (see the module docstring)."""
    t0 = time.perf_counter()
    for attempt in range(1, cfg.attempts + 1):
        specs = _object_specs(rng, n, cfg)
        goal = _draw_goal(rng, name, specs, cfg)
        if goal is None:
            log.debug("%s attempt %d: goal state did not fit", name, attempt)
            continue
        stub = _scene(name, cfg, specs, goal, goal)
        model = _UniformClearanceModel(stub, cfg.clearance_m)
        pusher = PushPathPlanner(model, PushPathConfig(search_time_s=cfg.push_time_s))
        c = _Construction(model, pusher, model.polygons(goal), goal.copy(), [])
        want_cycle = bool(rng.random() < cfg.cycle_chance)
        for i in rng.permutation(n):  # every object is moved at least once
            _move(rng, c, int(i), cfg)
        for _ in range(cfg.max_moves_factor * n - len(c.actions)):
            home = [i for i in range(n) if not _away(c, i, c.state[i][None], cfg)[0]]
            if not home:
                graph = dependency_graph(stub.with_start(np.round(c.state, 6)))
                if graph.has_cycle or (not want_cycle and nontrivial(graph, n)):
                    break
            i = int(rng.choice(home)) if home else int(rng.integers(n))
            _move(rng, c, i, cfg)
        scene = stub.with_start(np.round(c.state, 6))
        graph = dependency_graph(scene)
        if len(graph.nodes) < n or not all(_away(c, i, c.state[i][None], cfg)[0] for i in range(n)):
            log.debug("%s attempt %d: some object stayed at its goal", name, attempt)
            continue
        if not nontrivial(graph, n):
            log.debug("%s attempt %d: trivial (%d edges, no cycle)", name, attempt, len(graph.edges))
            continue
        extra = {"source": "remp-robot generate", "lower_bound": graph.lower_bound,
                 "witness_actions": len(c.actions),
                 "shapes": {s["id"]: s["kind"] for s in specs}}
        scene = Scene(scene.name, scene.workspace, scene.objects, extra)
        return GeneratedCase(scene, _witness(scene, c.actions), graph, attempt, time.perf_counter() - t0)
    raise GenerationError(f"{name}: no acceptable case of {n} objects in {cfg.attempts} attempts")


# ----------------------------------------------------------------------- many cases
def case_rng(seed: int, n: int, k: int) -> np.random.Generator:
    """The generator of case ``k`` of size ``n``: independent of the other cases."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(n), int(k)]))


@dataclass(frozen=True)
class WrittenCase:
    path: Path
    witness_path: Path
    case: GeneratedCase


def generate_cases(sizes: Iterable[int], per_size: int, seed: int, out_dir: str | Path,
                   cfg: GeneratorConfig = GeneratorConfig(),
                   on_case: Callable[[WrittenCase], None] | None = None) -> list[WrittenCase]:
    """Write ``gen-<n>.<k>.json`` (k = 1..per_size) for every size, and the witnesses.

    Witness plans go to ``out_dir/witness/gen-<n>.<k>.plan.json`` (a subfolder, so that
    the case folder holds nothing but cases).  Every written case is read back and
    checked with :func:`remp_robot.geometry.scene_rules.load_scene`.
    """
    from remp_robot.geometry.plan_check import check_plan
    from remp_robot.geometry.scene_rules import load_scene

    out = Path(out_dir)
    written = []
    for n in sizes:
        for k in range(1, per_size + 1):
            name = f"gen-{n}.{k}"
            case = generate_case(n, case_rng(seed, n, k), name, cfg)
            path = out / f"{name}.json"
            wpath = out / "witness" / f"{name}.plan.json"
            write_json(path, scene_to_dict(case.scene))
            write_json(wpath, plan_to_dict(case.witness))
            back = load_scene(path)  # raises on any rule the written case breaks
            verdict = check_plan(back, read_plan(wpath))  # as written, after rounding
            if not (verdict.valid and verdict.reached_goal):
                raise GenerationError(f"{name}: witness plan fails the check: {verdict.errors[:1]}")
            log.info("%s: %d objects, lower bound %d, witness %d actions, %.2f s (%d attempts)", name, n,
                     case.graph.lower_bound, case.witness.n_actions, case.time_s, case.attempts)
            w = WrittenCase(path, wpath, case)
            written.append(w)
            if on_case is not None:
                on_case(w)
    return written
