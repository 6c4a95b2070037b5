"""Pictures of cases, plans and perceived views (matplotlib, Agg: no display needed).

Everything is drawn in the workspace frame with y up (metres): the orthographic view
(row 0 = the y = 0 edge) is shown with ``origin="lower"`` so it lines up with polygons
and poses.  Used by the session report; ``plan_figure`` is what ``plan --draw`` needs
(a case, its start and goal footprints and every action of a plan, numbered).
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import FancyArrowPatch, Polygon as MplPolygon, Rectangle  # noqa: E402

from remp_robot.geometry.footprint import place_vertices  # noqa: E402
from remp_robot.model.files import atomic_path  # noqa: E402
from remp_robot.session.schemas import PerceivedObjectMsg  # noqa: E402

PUSH_COLOR = "#d62728"
PICK_COLOR = "#1f77b4"
PALETTE = ["#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#bfef45", "#fabed4",
           "#469990", "#dcbeff", "#9a6324", "#800000", "#aaffc3", "#808000", "#000075"]


def object_color(scene, i: int) -> str:
    o = scene.objects[i]
    return o.color if getattr(o, "color", None) else PALETTE[i % len(PALETTE)]


def setup_table(ax, width: float, depth: float, title: str | None = None) -> None:
    """Axes over the table: metres, y up, equal aspect, the table's edge drawn."""
    ax.add_patch(Rectangle((0, 0), width, depth, fill=False, lw=1.0, ec="0.3"))
    pad = 0.01
    ax.set_xlim(-pad, width + pad)
    ax.set_ylim(-pad, depth + pad)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)


def draw_view(ax, color: np.ndarray, resolution_m: float, alpha: float = 1.0) -> None:
    """The orthographic colour view under the table axes."""
    rows, cols = color.shape[:2]
    ax.imshow(color, origin="lower", extent=(0, cols * resolution_m, 0, rows * resolution_m), alpha=alpha,
              interpolation="nearest", zorder=0)


def draw_labels(ax, labels: np.ndarray, resolution_m: float, alpha: float = 0.3) -> None:
    """Each segment of a label image lightly tinted and edged in its own colour (0 stays clear)."""
    rows, cols = labels.shape
    rgba = np.zeros((rows, cols, 4))
    xs = (np.arange(cols) + 0.5) * resolution_m
    ys = (np.arange(rows) + 0.5) * resolution_m
    for k in np.unique(labels):
        if k == 0:
            continue
        col = PALETTE[(int(k) - 1) % len(PALETTE)]
        rgba[labels == k] = matplotlib.colors.to_rgba(col, alpha)
        ax.contour(xs, ys, (labels == k).astype(float), levels=[0.5], colors=[col], linewidths=1.3, zorder=2)
    ax.imshow(rgba, origin="lower", extent=(0, cols * resolution_m, 0, rows * resolution_m),
              interpolation="nearest", zorder=1)


def draw_polygon(ax, poly: np.ndarray, color: str = "k", fill: str | None = None, lw: float = 1.2,
                 ls: str = "-", alpha: float = 1.0, label: str | None = None, zorder: int = 3,
                 fontsize: float = 7) -> None:
    poly = np.asarray(poly, dtype=float)
    ax.add_patch(MplPolygon(poly, closed=True, fill=fill is not None, fc=fill or "none", ec=color, lw=lw, ls=ls,
                            alpha=alpha, zorder=zorder))
    if label:
        c = poly.mean(axis=0)
        ax.text(c[0], c[1], label, ha="center", va="center", fontsize=fontsize, zorder=zorder + 1,
                color="k", bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75))


def perceived_names(objects: Sequence[PerceivedObjectMsg], scene, state) -> list[tuple[str, str] | None]:
    """For each perceived object, ``(id, colour)`` of the case object observed nearest to it
    (``state``: the step's observed poses, the case's order), or None when none is within 5 cm."""
    if scene is None or state is None or len(state) != scene.n:
        return [None] * len(objects)
    st = np.asarray(state, dtype=float)
    out: list[tuple[str, str] | None] = []
    for o in objects:
        d = np.hypot(st[:, 0] - o.pose[0], st[:, 1] - o.pose[1])
        i = int(np.argmin(d)) if len(d) else -1
        out.append((scene.objects[i].id, object_color(scene, i)) if i >= 0 and d[i] < 0.05 else None)
    return out


def draw_perceived(ax, objects: Sequence[PerceivedObjectMsg],
                   names: Sequence[tuple[str, str] | None] | None = None) -> None:
    """Perceived outlines (``remp.Perception`` objects: polygon, pose) with their height and,
    where ``names`` gives one, the object's id in its own colour (else the segment's index)."""
    for i, o in enumerate(objects):
        poly = np.asarray(o.polygon, dtype=float)
        draw_polygon(ax, poly, color="white", lw=1.6, zorder=3)
        draw_polygon(ax, poly, color="black", lw=0.7, zorder=3)
        x, y, th = o.pose
        L = 0.025
        ax.plot([x, x + L * np.cos(th)], [y, y + L * np.sin(th)], color="black", lw=1.0, zorder=4)
        ax.plot([x], [y], "o", ms=2.5, color="black", zorder=4)
        h = o.height_m
        name = names[i] if names is not None and i < len(names) else None
        tag, col = (name[0], name[1]) if name else (f"#{i}", "black")
        ax.text(x, y - 0.012, tag + (f" {h * 1e3:.0f} mm" if h else ""), ha="center", va="top", fontsize=6.5,
                color=col, fontweight="bold" if name else "normal", zorder=5,
                bbox=dict(boxstyle="round,pad=0.12", fc="white", ec=col if name else "none", lw=0.8, alpha=0.85))


def draw_scene_state(ax, scene, state: np.ndarray | None = None, *, goal: bool = True, ids: bool = True,
                     at_goal: Iterable[bool] | None = None) -> None:
    """Footprints at ``state`` (default the start; filled, push objects hatched) and, with
    ``goal``, the goal footprints as dashed outlines joined to them by a thin line."""
    state = scene.start_state if state is None else np.asarray(state, dtype=float)
    flags = list(at_goal) if at_goal is not None else [False] * scene.n
    for i, o in enumerate(scene.objects):
        col = object_color(scene, i)
        if goal:
            gpoly = place_vertices(o.polygon, o.goal)
            draw_polygon(ax, gpoly, color=col, lw=1.4, ls="--", zorder=2)
            if ids:
                g = gpoly.mean(axis=0)
                ax.text(g[0], g[1], f"goal {o.id}", ha="center", va="center", fontsize=6, color=col, zorder=2,
                        alpha=0.9)
        poly = place_vertices(o.polygon, state[i])
        push = o.primitive.value == "push"
        ax.add_patch(MplPolygon(poly, closed=True, fc=col, ec="k", lw=1.0, alpha=0.55, zorder=3,
                                hatch="///" if push else None))
        if ids:
            c = poly.mean(axis=0)
            tag = o.id + (" ✓" if flags[i] else "")
            ax.text(c[0], c[1], tag, ha="center", va="center", fontsize=7, zorder=6,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))


def draw_action(ax, scene, object_id: str, primitive: str, path: np.ndarray, number: int | None = None,
                emphasis: bool = True) -> None:
    """A pick-n-place as a curved arrow from start to end; a push as its path (waypoints
    joined, arrow at the end); the object's footprint at the end, dotted."""
    path = np.asarray(path, dtype=float)
    color = PUSH_COLOR if primitive == "push" else PICK_COLOR
    lw = 2.2 if emphasis else 1.2
    alpha = 1.0 if emphasis else 0.6
    if object_id in scene.ids:
        o = scene.objects[scene.index(object_id)]
        draw_polygon(ax, place_vertices(o.polygon, path[-1]), color=color, lw=lw * 0.7, ls=":", alpha=alpha, zorder=5)
    if primitive == "push":
        ax.plot(path[:, 0], path[:, 1], "-", color=color, lw=lw, alpha=alpha, zorder=6, solid_capstyle="round")
        ax.plot(path[1:-1, 0], path[1:-1, 1], "o", ms=2.5, color=color, alpha=alpha, zorder=6)
        a, b = (path[-2, :2], path[-1, :2]) if len(path) >= 2 else (path[0, :2], path[0, :2])
        ax.add_patch(FancyArrowPatch(tuple(a), tuple(b), arrowstyle="-|>", mutation_scale=12 if emphasis else 8,
                                     color=color, lw=lw, alpha=alpha, zorder=7))
    else:
        ax.add_patch(FancyArrowPatch(tuple(path[0, :2]), tuple(path[-1, :2]), connectionstyle="arc3,rad=0.25",
                                     arrowstyle="-|>", mutation_scale=14 if emphasis else 9, color=color, lw=lw,
                                     alpha=alpha, zorder=7))
    if number is not None:
        m = path[len(path) // 2, :2] if primitive == "push" else (path[0, :2] + path[-1, :2]) / 2
        ax.text(m[0], m[1], str(number), fontsize=7, color="white", ha="center", va="center", zorder=8,
                bbox=dict(boxstyle="circle,pad=0.2", fc=color, ec="none", alpha=alpha))


def draw_plan(ax, scene, plan, emphasis_all: bool = False) -> None:
    """Every action of ``plan`` numbered from 1 (the first one emphasised, or all of them)."""
    for k, a in enumerate(plan.actions):
        draw_action(ax, scene, a.object_id, a.primitive.value, a.path, number=k + 1, emphasis=emphasis_all or k == 0)


def legend(ax, loc: str = "upper right") -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(fc="0.7", ec="k", hatch="///", label="observed (hatched: push)"),
               Line2D([], [], color="0.3", ls="--", lw=1.4, label="goal"),
               Line2D([], [], color=PICK_COLOR, lw=2, label="pick-n-place"),
               Line2D([], [], color=PUSH_COLOR, lw=2, label="push")]
    ax.legend(handles=handles, loc=loc, fontsize=6.5, framealpha=0.8)


def save(fig, path: str | Path, dpi: int = 110) -> Path:
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return path


def plan_figure(scene, plan, out: str | Path, title: str | None = None) -> Path:
    """A case and a plan (``remp-robot plan --draw``): start footprints, goals dashed,
    actions numbered in order (pick-n-place arrows, push paths)."""
    w, d = scene.workspace.width, scene.workspace.depth
    fig, ax = plt.subplots(figsize=(6.5, 6.5 * d / w + 0.6))
    setup_table(ax, w, d, title or f"{scene.name}: {plan.planner}, {plan.n_actions} actions"
                + ("" if plan.solved else " (not solved)"))
    draw_scene_state(ax, scene)
    draw_plan(ax, scene, plan, emphasis_all=True)
    legend(ax)
    return save(fig, out)


def timeline_figure(steps: Sequence[dict], out: str | Path) -> Path:
    """Per step, on one wall-clock axis: looking (survey move + grab + perception),
    planning and acting; ``steps``: dicts with ``look_s``, ``perceive_s``, ``plan_s``,
    ``act_s`` (missing = 0) and ``robot_time_s``."""
    colors = ("#9ecae1", "#3182bd", "#fd8d3c", "#31a354")  # the rows: survey move, perception, planning, motion
    fig, ax = plt.subplots(figsize=(9.0, 2.2))
    t = 0.0
    for s in steps:
        look, per, plan, act = (float(s.get(k) or 0.0) for k in ("look_s", "perceive_s", "plan_s", "act_s"))
        move = max(look - per, 0.0)  # the look includes perception: its move/grab part, then perception
        for y, (x0, dx) in enumerate([(t, move), (t + move, per), (t + look, plan), (t + look + plan, act)]):
            if dx > 0:
                ax.broken_barh([(x0, dx)], (y - 0.4, 0.8), facecolors=colors[y], edgecolor="white", lw=0.5)
        ax.axvline(t, color="0.8", lw=0.6, zorder=0)
        ax.text(t, len(colors) - 0.45, f"{s.get('step', '')}", fontsize=7, color="0.4", va="bottom")
        t += look + plan + act
    ax.set_yticks(range(len(colors)))
    ax.set_yticklabels(["survey move", "perception", "planning", "motion"], fontsize=8)
    ax.set_ylim(-0.6, len(colors) + 0.1)
    ax.set_xlim(0, max(t, 1e-3) * 1.01)
    ax.set_xlabel("wall-clock seconds (step numbers on top)", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    return save(fig, out)
