"""The paper's Fig. 4: actions and robot time per case, one series per planner."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from remp_robot.bench.runner import RunRow
from remp_robot.bench.table import per_case, planner_order


def plot_fig4(rows: Sequence[RunRow], path: str | Path, title: str | None = None) -> Path:
    """Grouped bars per case (means over solved trials) with the action lower bound.

    A planner that solved no trial of a case gets a red ``×`` on the axis instead of a
    bar.  Written with matplotlib's Agg backend (no display needed).
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    cases = per_case(rows)
    planners = planner_order(rows)
    x = list(range(len(cases)))
    width = 0.8 / max(1, len(planners))
    fig = Figure(figsize=(max(7.0, 0.45 * len(cases) + 2.0), 6.0), layout="constrained")
    ax_a, ax_t = fig.subplots(2, 1, sharex=True)
    colors = matplotlib.colormaps["tab10"].colors
    fail_label = {id(ax_a): "no trial solved", id(ax_t): "no trial solved"}
    for k, p in enumerate(planners):
        off = [xi - 0.4 + width * (k + 0.5) for xi in x]
        for ax, attr in ((ax_a, "actions_mean"), (ax_t, "robot_time_mean_s")):
            vals = [getattr(c.cells[p], attr) for c in cases]
            ax.bar([o for o, v in zip(off, vals) if v is not None], [v for v in vals if v is not None],
                   width=width, color=colors[k % len(colors)], label=p)
            fails = [o for o, v in zip(off, vals) if v is None]
            if fails:
                ax.scatter(fails, [0] * len(fails), marker="x", color="red", zorder=3, clip_on=False,
                           label=fail_label.pop(id(ax), None))
    ax_a.scatter(x, [c.lower_bound for c in cases], marker="_", s=300, color="black", zorder=4,
                 label="lower bound")
    ax_a.set_ylabel("number of actions")
    ax_t.set_ylabel("robot time (s)")
    ax_t.set_xticks(x, [c.case for c in cases], rotation=60, ha="right", fontsize=8)
    ax_t.set_xlabel("case")
    handles, labels = ax_a.get_legend_handles_labels()
    seen = dict(zip(labels, handles))
    ax_a.legend(seen.values(), seen.keys(), fontsize=8, ncol=min(4, len(seen)))
    for ax in (ax_a, ax_t):
        ax.grid(axis="y", alpha=0.3)
        ax.set_xlim(-0.6, len(cases) - 0.4)
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
