"""The paper's figures (Fig. 4-7) as functions of a :class:`~lfdpso_pin.planner.Plan`.

Every function draws into a given Matplotlib axes (or makes a new figure) and returns the axes,
so the figures can be composed in a notebook. Lengths are drawn in ``unit`` (cm by default, as
in the paper).
"""

from __future__ import annotations

import numpy as np

from ._io import atomic_path
from .errors import LfdPsoError

__all__ = ["plot_trajectory_3d", "plot_axes", "plot_fitness", "save_paper_figures"]

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _scale(unit: str) -> float:
    if unit not in _UNITS:
        raise LfdPsoError(f"unit must be one of {', '.join(_UNITS)}, got {unit!r}")
    return 1.0 / _UNITS[unit]


def _sphere(ax, center, radius, color, alpha):
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    ax.plot_surface(center[0] + radius * np.cos(u) * np.sin(v), center[1] + radius * np.sin(u) * np.sin(v),
                    center[2] + radius * np.cos(v), color=color, alpha=alpha, linewidth=0, shade=True)


def plot_trajectory_3d(plan, ax=None, *, lfd: bool = True, adapted: bool = True, unit: str = "cm",
                       title: str | None = None):
    """End-effector path(s) in 3-D with the obstacles: Fig. 4 (``adapted=False``) and Fig. 5.

    Waypoints inside an obstacle (with R_safe) are marked with crosses.
    """
    import matplotlib.pyplot as plt

    s = _scale(unit)
    if ax is None:
        ax = plt.figure(figsize=(6, 5)).add_subplot(projection="3d")
    r_safe = plan.report.get("r_safe", 0.0)
    for k, (x, y, z, r) in enumerate(plan.obstacles):
        _sphere(ax, np.array([x, y, z]) * s, r * s, "tab:blue", 0.25)
    curves = []
    if lfd:
        curves.append((plan.ee_lfd, "tab:red", "LfD (MPG)"))
    if adapted:
        curves.append((plan.ee, "tab:green", "adapted (PSO)"))
    for P, color, label in curves:
        ax.plot(*(P * s).T, "-o", color=color, ms=2.5, lw=1.5, label=label)
        if len(plan.obstacles):
            d = np.linalg.norm(P[:, None, :] - plan.obstacles[None, :, :3], axis=2) - plan.obstacles[:, 3]
            hit = (d < r_safe).any(axis=1)
            if hit.any():
                ax.scatter(*(P[hit] * s).T, marker="x", color="k", s=30, label=f"{label}: in collision ({hit.sum()})")
    ax.scatter(*(plan.ee_lfd[0] * s), color="k", s=30, marker="s", label="start")
    ax.scatter(*(plan.query * s), color="gold", edgecolor="k", s=60, marker="*", label="query")
    ax.set_xlabel(f"x [{unit}]"), ax.set_ylabel(f"y [{unit}]"), ax.set_zlabel(f"z [{unit}]")
    pts = np.vstack([plan.ee_lfd, plan.ee, plan.obstacles[:, :3] if len(plan.obstacles) else plan.ee]) * s
    lo, hi = pts.min(0), pts.max(0)
    c, half = (lo + hi) / 2, (hi - lo).max() / 2 + (plan.obstacles[:, 3].max() * s if len(plan.obstacles) else 0)
    ax.set_xlim(c[0] - half, c[0] + half), ax.set_ylim(c[1] - half, c[1] + half), ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize=7)
    if title:
        ax.set_title(title)
    return ax


def plot_axes(plan, axes=None, *, unit: str = "cm", space: str = "cartesian"):
    """Per axis: the initial trajectory, the modification and the final trajectory (Fig. 6).

    ``space="joint"`` draws the joint trajectories (rad) instead of the end-effector path.
    """
    import matplotlib.pyplot as plt

    if space == "joint":
        P0, P1, s, labels, u = plan.q_lfd, plan.q, 1.0, [f"q{j + 1}" for j in range(plan.q.shape[1])], "rad"
    else:
        P0, P1, s, labels, u = plan.ee_lfd, plan.ee, _scale(unit), ["x", "y", "z"], unit
    d = P0.shape[1]
    if axes is None:
        _, axes = plt.subplots(d, 2, figsize=(9, 2.0 * d + 0.6), sharex=True, squeeze=False)
    n = np.arange(len(P0))
    for j in range(d):
        a, b = axes[j]
        a.plot(n, P0[:, j] * s, color="tab:red", label="initial (LfD)")
        a.plot(n, P1[:, j] * s, color="tab:green", label="final")
        a.set_ylabel(f"{labels[j]} [{u}]")
        b.plot(n, (P1[:, j] - P0[:, j]) * s, color="tab:purple", label="modification")
        b.axhline(0, color="0.7", lw=0.8)
        if j == 0:
            a.legend(fontsize=7), b.legend(fontsize=7)
    axes[-1][0].set_xlabel("waypoint n"), axes[-1][1].set_xlabel("waypoint n")
    return axes


def plot_fitness(plans, ax=None, *, labels=None, log: bool = True):
    """Best fitness at every iteration (Fig. 7), for one plan or several (one curve each)."""
    import matplotlib.pyplot as plt

    if not isinstance(plans, (list, tuple)):
        plans = [plans]
    if ax is None:
        ax = plt.figure(figsize=(6, 3.5)).add_subplot()
    for k, p in enumerate(plans):
        h = getattr(p, "fitness", p)
        ax.plot(np.arange(len(h)), h, label=labels[k] if labels else None)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("iteration"), ax.set_ylabel("fitness")
    ax.grid(True, which="both", alpha=0.3)
    if labels:
        ax.legend(fontsize=7)
    return ax


def _savefig(fig, path) -> None:
    """``fig.savefig`` written atomically: a failed save leaves an existing PNG untouched."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def save_paper_figures(plan, out_dir, *, others=None, unit: str = "cm") -> list:
    """Write Fig. 4-7 of ``plan`` as PNGs into ``out_dir``; ``others`` maps labels to plans for Fig. 7."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, kwargs, title in (("fig4_lfd_collision.png", dict(adapted=False), "Fig. 4: LfD trajectory"),
                                ("fig5_adapted.png", dict(), "Fig. 5: adapted trajectory")):
        ax = plot_trajectory_3d(plan, unit=unit, title=title, **kwargs)
        ax.figure.tight_layout()
        _savefig(ax.figure, out / name)
        plt.close(ax.figure)
        paths.append(out / name)
    axes = plot_axes(plan, unit=unit)
    axes[0][0].figure.suptitle("Fig. 6: initial trajectory, modification, final trajectory")
    axes[0][0].figure.tight_layout()
    _savefig(axes[0][0].figure, out / "fig6_axes.png")
    plt.close(axes[0][0].figure)
    paths.append(out / "fig6_axes.png")
    curves = {"this plan": plan, **(others or {})}
    ax = plot_fitness(list(curves.values()), labels=list(curves))
    ax.set_title("Fig. 7: fitness at every iteration")
    ax.figure.tight_layout()
    _savefig(ax.figure, out / "fig7_fitness.png")
    plt.close(ax.figure)
    paths.append(out / "fig7_fitness.png")
    return paths
