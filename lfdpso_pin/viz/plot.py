"""The paper's figures (Fig. 4-7) as functions of a :class:`~lfdpso_pin.planner.Plan`.

Every function draws into a given Matplotlib axes (or makes a new figure) and returns the axes,
so the figures can be composed in a notebook. Lengths are drawn in ``unit`` (cm by default, as
in the paper).
"""

from __future__ import annotations

import numpy as np

from .._base.io import atomic_path
from .._base.validation import as_array
from ..errors import LfdPsoError

__all__ = [
    "avoidance_view",
    "plot_trajectory_3d",
    "plot_projection",
    "projection_basis",
    "plot_axes",
    "plot_fitness",
    "save_paper_figures",
    "min_clearance",
]

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def avoidance_view(ee_lfd, ee) -> np.ndarray:
    """The direction to look along so that the avoidance is seen: normal to the deviation and the path.

    The adapted path differs from the LfD path mostly along one direction ``u_dev`` (the first
    principal axis of the deviations ``ee - ee_lfd``). Looking along ``u_dev`` both paths lie on
    top of each other; looking along any direction normal to it shows the whole deviation. Of
    those, the returned one is also normal to the LfD path's own largest extent across ``u_dev``,
    so that the path is seen side-on and the detour is not folded into its length.
    Without deviation: the normal of the LfD path's best-fit plane (its shape seen best).

    Parameters
    ----------
    ee_lfd, ee : array_like, (N, 3)
        The LfD and the adapted end-effector paths, in one frame.

    Returns
    -------
    ndarray, (3,)
        A unit vector in that frame. Its sign is free: a viewer may look from either side.
    """
    P0 = as_array(ee_lfd, "ee_lfd", (None, 3))
    if len(P0) < 2:
        raise LfdPsoError(f"ee_lfd must hold at least 2 waypoints, got {len(P0)}")
    P1 = as_array(ee, "ee", (len(P0), 3))
    C = P0 - P0.mean(axis=0)
    scale = max(float(np.abs(C).max()), float(np.abs(P0).max()), 1e-12)
    D = P1 - P0
    if float(np.abs(D).max()) <= 1e-9 * scale:
        return np.linalg.svd(C, full_matrices=True)[2][-1]  # the path's plane normal
    u_dev = np.linalg.svd(D, full_matrices=True)[2][0]
    # The path's extent across the deviation: its largest principal axis once u_dev is projected out.
    C_perp = C - np.outer(C @ u_dev, u_dev)
    u_path = np.linalg.svd(C_perp, full_matrices=True)[2][0]
    u_path -= (u_path @ u_dev) * u_dev
    if np.linalg.norm(u_path) < 1e-6:  # a path straight along the deviation: any normal will do
        u_path = np.cross(u_dev, np.eye(3)[int(np.argmin(np.abs(u_dev)))])
    v = np.cross(u_dev, u_path / np.linalg.norm(u_path))
    return v / np.linalg.norm(v)


def _scale(unit: str) -> float:
    if unit not in _UNITS:
        raise LfdPsoError(f"unit must be one of {', '.join(_UNITS)}, got {unit!r}")
    return 1.0 / _UNITS[unit]


#: Obstacles are magenta in the figures as in the MeshCat viewer; LfD red, adapted green.
OBSTACLE_COLOR, LFD_COLOR, ADAPTED_COLOR = "#d81be0", "tab:red", "tab:green"


def _sphere(ax, center, radius, color, alpha):
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    ax.plot_surface(
        center[0] + radius * np.cos(u) * np.sin(v),
        center[1] + radius * np.sin(u) * np.sin(v),
        center[2] + radius * np.cos(v),
        color=color,
        alpha=alpha,
        linewidth=0,
        shade=True,
    )


def _curves(plan, lfd: bool, adapted: bool) -> list:
    curves = []
    if lfd:
        curves.append((plan.ee_lfd, LFD_COLOR, "LfD (MPG)"))
    if adapted:
        curves.append((plan.ee, ADAPTED_COLOR, "adapted (PSO)"))
    return curves


def _hits(plan, P) -> np.ndarray:
    """End-effector waypoints within R + R_safe of some sphere (the paper's delta of eq. 13)."""
    if not len(plan.spheres):
        return np.zeros(len(P), dtype=bool)
    from ..planning.report import as_report

    r_safe = as_report(plan.report).planner.r_safe or 0.0
    d = np.linalg.norm(P[:, None, :] - plan.spheres[None, :, :3], axis=2) - plan.spheres[:, 3]
    return (d < r_safe).any(axis=1)


def min_clearance(plan, P, substeps: int = 10) -> float:
    """Smallest ``d - R`` of an end-effector path to the plan's spheres, metres (negative: inside).

    Measured at the waypoints and ``substeps`` linear sub-steps per segment (the planner's
    ``report.ee.min_clearance_m`` for the adapted path); ``inf`` without obstacles.
    """
    from ..world.collision import interpolate_path

    if not len(plan.spheres):
        return float("inf")
    Q = interpolate_path(np.asarray(P, dtype=float), substeps)
    d = np.linalg.norm(Q[:, None, :] - plan.spheres[None, :, :3], axis=2) - plan.spheres[:, 3]
    return float(d.min())


def _clearance_text(plan, curves) -> str:
    """What the figure shows about clearance, in words: end effector per curve, the whole arm if known."""
    # Short lines: the axes may be one of three side by side.
    lines = [
        "end-effector min clearance (waypoints + 10 sub-steps):",
        "; ".join(f"{label}: {min_clearance(plan, P) * 1e3:.2f} mm" for P, _, label in curves),
    ]
    from ..planning.report import as_report

    arm = as_report(plan.report).arm
    if arm is not None and arm.colliding_waypoints is not None:
        lfd = "?" if arm.colliding_waypoints_lfd is None else arm.colliding_waypoints_lfd
        lines += [
            f"whole arm (all links), waypoints in contact: LfD {lfd} -> plan {arm.colliding_waypoints}",
            "(the crosses count end-effector waypoints)",
        ]
    return "\n".join(lines)


def _view_angles(plan) -> tuple[float, float]:
    """Matplotlib (elev, azim), degrees, looking along :func:`~lfdpso_pin.plot.avoidance_view` (from above)."""
    v = avoidance_view(plan.ee_lfd, plan.ee)
    v = -v if v[2] < 0 else v
    return float(np.degrees(np.arcsin(np.clip(v[2], -1, 1)))), float(np.degrees(np.arctan2(v[1], v[0])))


def plot_trajectory_3d(
    plan,
    ax=None,
    *,
    lfd: bool = True,
    adapted: bool = True,
    unit: str = "cm",
    title: str | None = None,
    view="auto",
    clearance: bool = True,
):
    """End-effector path(s) in 3-D with the obstacles: Fig. 4 (``adapted=False``) and Fig. 5.

    End-effector waypoints within R + R_safe of an obstacle are marked with crosses (the
    paper's criterion; the whole arm is checked in ``plan.report``).

    Parameters
    ----------
    view : "auto", None or (elev, azim)
        ``"auto"``: look along :func:`~lfdpso_pin.plot.avoidance_view`, normal to the main
        deviation of the adapted path from the LfD path, so that the detour is not hidden
        behind the LfD path (the same view for Fig. 4 and 5). ``None``: Matplotlib's default.
    clearance : bool, default True
        Print the minimum clearance of each drawn path (and the whole-arm count, if the report
        has it) under the axes.
    """
    import matplotlib.pyplot as plt

    s = _scale(unit)
    if ax is None:
        ax = plt.figure(figsize=(6, 5)).add_subplot(projection="3d")
    for x, y, z, r in plan.spheres:
        _sphere(ax, np.array([x, y, z]) * s, r * s, OBSTACLE_COLOR, 0.2)
    curves = _curves(plan, lfd, adapted)
    for P, color, label in curves:
        ax.plot(*(P * s).T, "-o", color=color, ms=2.5, lw=1.5, label=label)
        hit = _hits(plan, P)
        if hit.any():
            ax.scatter(
                *(P[hit] * s).T,
                marker="x",
                color="k",
                s=30,
                label=f"{label}: end-effector waypoints in R + R_safe ({hit.sum()})",
            )
    ax.scatter(*(plan.ee_lfd[0] * s), color="k", s=30, marker="s", label="start")
    ax.scatter(*(plan.query * s), color="gold", edgecolor="k", s=60, marker="*", label="query")
    ax.set_xlabel(f"x [{unit}]"), ax.set_ylabel(f"y [{unit}]"), ax.set_zlabel(f"z [{unit}]")
    pts = np.vstack([plan.ee_lfd, plan.ee, plan.spheres[:, :3] if len(plan.spheres) else plan.ee]) * s
    lo, hi = pts.min(0), pts.max(0)
    c, half = (lo + hi) / 2, (hi - lo).max() / 2 + (plan.spheres[:, 3].max() * s if len(plan.spheres) else 0)
    ax.set_xlim(c[0] - half, c[0] + half), ax.set_ylim(c[1] - half, c[1] + half), ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))
    if view == "auto":
        ax.view_init(*_view_angles(plan))
    elif view is not None:
        elev, azim = view
        ax.view_init(elev, azim)
    ax.legend(loc="upper left", fontsize=7)
    if clearance and len(plan.spheres):
        ax.text2D(0.0, -0.06, _clearance_text(plan, curves), transform=ax.transAxes, fontsize=7, va="top")
    if title:
        ax.set_title(title)
    return ax


def projection_basis(ee_lfd, ee) -> np.ndarray:
    """Orthonormal axes (3, 2) of the plane that shows the avoidance: ``P @ B`` projects points onto it.

    Column 1 runs along the LfD path (start to goal, left to right), column 2 is the main direction
    of the deviation ``ee - ee_lfd`` within the plane (its largest component positive); the plane
    is normal to :func:`~lfdpso_pin.plot.avoidance_view`.
    """
    ee_lfd, ee = np.asarray(ee_lfd, dtype=float), np.asarray(ee, dtype=float)
    v = avoidance_view(ee_lfd, ee)
    D = ee - ee_lfd
    D = D - np.outer(D @ v, v)
    if np.abs(D).max() > 1e-12:
        e2 = np.linalg.svd(D)[2][0]
    else:  # no deviation: the path's own largest extent, horizontal
        e2 = np.cross(v, np.linalg.svd(ee_lfd - ee_lfd.mean(0))[2][0])
    e2 -= (e2 @ v) * v
    e2 /= np.linalg.norm(e2)
    e2 = -e2 if e2[np.argmax(np.abs(e2))] < 0 else e2  # its main component positive: readable labels
    e1 = np.cross(e2, v)
    e1 = -e1 if (ee_lfd[-1] - ee_lfd[0]) @ e1 < 0 else e1  # the path runs left to right
    return np.stack([e1, e2], axis=1)


def plot_projection(
    plan, ax=None, *, lfd: bool = True, adapted: bool = True, unit: str = "cm", title: str | None = None
):
    """The end-effector paths projected onto the plane that shows the avoidance (2-D, true lengths).

    The vertical axis is the main direction of the deviation (adapted - LfD), the horizontal one
    the LfD path's extent across it; the view direction is
    :func:`~lfdpso_pin.plot.avoidance_view`. Spheres project to discs of their radius; the axis
    labels give each axis as a unit vector of the plan's frame.
    """
    import matplotlib.pyplot as plt

    s = _scale(unit)
    if ax is None:
        ax = plt.figure(figsize=(5, 4.5)).add_subplot()
    B = projection_basis(plan.ee_lfd, plan.ee)
    for x, y, z, r in plan.spheres:
        c = np.array([x, y, z]) @ B * s
        ax.add_patch(plt.Circle(tuple(c), r * s, color=OBSTACLE_COLOR, alpha=0.25, lw=0))
    curves = _curves(plan, lfd, adapted)
    for P, color, label in curves:
        Q = P @ B * s
        ax.plot(*Q.T, "-o", color=color, ms=2.5, lw=1.5, label=label)
        hit = _hits(plan, P)
        if hit.any():
            ax.scatter(*Q[hit].T, marker="x", color="k", s=30, zorder=3)
    ax.scatter(*(plan.ee_lfd[0] @ B * s), color="k", s=30, marker="s", zorder=3)
    ax.scatter(*(plan.query @ B * s), color="gold", edgecolor="k", s=60, marker="*", zorder=3)
    vec = lambda e: "(" + ", ".join(f"{c:+.2f}" for c in e) + ")"  # noqa: E731
    ax.set_xlabel(f"along the path: {vec(B[:, 0])} . p [{unit}]")
    ax.set_ylabel(f"across, the detour: {vec(B[:, 1])} . p [{unit}]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.set_title(title or "projection normal to the avoidance", fontsize=9)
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
    what = "joint" if space == "joint" else "end-effector"
    for j in range(d):
        a, b = axes[j]
        a.plot(n, P0[:, j] * s, color=LFD_COLOR, label="initial (LfD)")
        a.plot(n, P1[:, j] * s, color=ADAPTED_COLOR, label="final")
        a.set_ylabel(f"{labels[j]} [{u}]")
        b.plot(n, (P1[:, j] - P0[:, j]) * s, color="tab:purple", label="modification")
        b.axhline(0, color="0.7", lw=0.8)
        b.set_ylabel(f"modification {labels[j]} [{u}]")
        if j == 0:
            a.legend(fontsize=7), b.legend(fontsize=7)
            a.set_title(f"{what} trajectory", fontsize=9)
            b.set_title("modification = final - initial (eq. 8)", fontsize=9)
    axes[-1][0].set_xlabel(f"{what} waypoint n"), axes[-1][1].set_xlabel(f"{what} waypoint n")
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
    ax.set_xlabel("iteration"), ax.set_ylabel("best fitness (each plan's own objective)")
    ax.grid(True, which="both", alpha=0.3)
    if labels:
        # Below the axes: inside, it would cover the curves it names.
        ax.legend(
            fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2 if len(plans) > 3 else 1, frameon=False
        )
    return ax


def _savefig(fig, path) -> None:
    """``fig.savefig`` written atomically: a failed save leaves an existing PNG untouched."""
    with atomic_path(path) as tmp:
        # "tight" keeps what lies outside the axes (the legend under Fig. 7, the clearance text).
        fig.savefig(tmp, dpi=120, format="png", bbox_inches="tight")


def save_paper_figures(plan, out_dir, *, others=None, unit: str = "cm") -> list:
    """Write Fig. 4-7 of ``plan`` as PNGs into ``out_dir``; ``others`` maps labels to plans for Fig. 7."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from pathlib import Path

    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, kwargs, title in (
        ("fig4_lfd_collision.png", dict(adapted=False), "Fig. 4: LfD trajectory"),
        ("fig5_adapted.png", dict(), "Fig. 5: adapted trajectory"),
    ):
        # 3-D, seen across the avoidance, and the 2-D projection on which the detour is true to scale.
        fig = plt.figure(figsize=(11, 5))
        plot_trajectory_3d(plan, fig.add_subplot(1, 2, 1, projection="3d"), unit=unit, title=title, **kwargs)
        plot_projection(plan, fig.add_subplot(1, 2, 2), unit=unit, **kwargs)
        fig.tight_layout()
        _savefig(fig, out / name)
        plt.close(fig)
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
