"""LfD-PSO vs the DMP community's own answer: an obstacle-avoidance coupling term (``movement_primitives``).

Why optimize at all, when a DMP can avoid obstacles by itself through a coupling term (Park et al.
2008; Hoffmann et al. 2009; Ijspeert et al. 2013)? This script runs both on the same scenes.

Scenes (paper arm, MPG learned from the 75 grid demonstrations): the paper scene (query (12, -4, 4)
cm, spheres (15, -1, -5) r 4 and (10, -2, -14) r 2 cm) and the 20 random Cartesian scenes of
``bench_cartesian`` (its generator and seed, so the very same scenes), R_safe 1 mm.

Methods, all on the end-effector path:

* **LfD**: the generalizer's end-effector path, no obstacle handling (the reference for deviation).
* **coupling term**: ``movement_primitives.dmp.DMP`` (3-D, 20 weights per dimension, its default
  integration: RK4 at 1 ms) fitted by ``imitate`` to the LfD end-effector path, rolled out with
  ``open_loop(coupling_term=...)``. ``CouplingTermObstacleAvoidance3D(centre, gamma, beta)`` handles a
  point obstacle; one term per sphere centre, their ``coupling(y, yd)`` outputs summed. It knows no
  radius and no R_safe. Rows: its default (gamma 1000, beta 20/pi = 6.37), and the **oracle**: per
  scene, the best of a sweep gamma in {1e2, 3.2e2, ..., 1e5} (7 values) x beta in {2, 6.37, 20}
  (21 settings), best = the clear setting (below) with goal error <= 5 mm and the smallest RMS
  deviation; if none qualifies, the clear one with the smallest goal error; if none is clear, the
  largest minimum clearance. **The oracle is not a method a user has**: it needs the scene's
  collision check and all 21 rollouts to pick its setting, and the chosen setting changes from
  scene to scene. Its time is that of the one chosen rollout; the sweep's own time is reported apart.
* **ours**: ``LfdPsoPlanner`` at its defaults (seed 0), and every other optimizer setting the
  installed planner offers: a swarm-only row (``optimizer="pso"`` and/or ``polish=False``) when
  its default is something else; extra rows with ``--ours LABEL='{"key": value}'``. Time = the
  report's ``wall_time_s`` (GPR prediction, swarm, IK, checks); its path is FK of the executed ``q``.

Metrics (end-effector path, against the spheres with their radii):

* success: no waypoint within R + R_safe of a sphere and no point inside a sphere at 10 linear
  sub-steps per segment (the planner's ``ee_collision_free`` criterion), and no NaN;
* minimum clearance: ``min(d - R)`` over the waypoints and sub-steps, mm (negative = penetration);
* RMS deviation from the LfD path at the same samples, mm; goal error ``|P_N - query|``, mm;
* jerk: integrated squared jerk ``sum_k |P'''_k|^2 dt`` (third finite differences, as in
  ``bench_planners``), m^2/s^5;
* time: CPU seconds of this process per query (medians over scenes): the machine is shared, so
  wall time includes waiting for a core; the code is single-threaded, so CPU time is what an idle
  machine shows. Wall medians are in the text.

Usage::

    python benchmarks/bench_coupling.py [--quick] [--out results/bench] [--scenes 20] [--ours LABEL=JSON ...]

Writes ``bench_coupling.md`` (and ``bench_coupling.png``: the paper scene's paths).
"""

from __future__ import annotations

import inspect
import json
import time
import warnings

import bench_cartesian as BC

# harness (first of these) pins BLAS threads before numpy is imported.
import harness as C
import numpy as np
from bench_planners import jerk_cost

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations
from lfdpso_pin.collision import interpolate_path
from lfdpso_pin.errors import ExtrapolationWarning
from lfdpso_pin.fitness import SphereObstacles
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY
from lfdpso_pin.plot import OBSTACLE_COLOR, projection_basis

R_SAFE = BC.R_SAFE
SUBSTEPS = 10
N_WEIGHTS = 20
GAMMAS = tuple(float(g) for g in np.logspace(2, 5, 7))
BETAS = (2.0, 20.0 / np.pi, 20.0)
DEFAULT_SETTING = (1000.0, 20.0 / np.pi)  # CouplingTermObstacleAvoidance3D's defaults
GOAL_TOL = 0.005  # m, for the oracle's choice only
LFD, CT_DEFAULT, CT_ORACLE = (
    "LfD (no obstacle handling)",
    "coupling term, default (gamma 1e3, beta 6.37)",
    "coupling term, per-scene best of 21 (oracle)",
)


# ----------------------------------------------------------------------------- the coupling term
class SummedCoupling:
    """Several coupling terms acting as one: ``open_loop`` takes a single object with ``coupling(y, yd)``."""

    def __init__(self, terms):
        self.terms = list(terms)

    def coupling(self, y, yd):
        cd, cdd = np.zeros_like(y), np.zeros_like(y)
        for term in self.terms:
            a, b = term.coupling(y, yd)
            cd += a
            cdd += b
        return cd, cdd


def coupling_rollout(t, P_lfd, centres, gamma, beta):
    """Fit a 3-D DMP to the LfD end-effector path and roll it out with the summed obstacle terms.

    Returns the path sampled at ``t`` (N, 3) and the (wall, CPU) time of fit + rollout.
    """
    from movement_primitives.dmp import DMP, CouplingTermObstacleAvoidance3D

    t0, c0 = time.perf_counter(), time.process_time()
    dmp = DMP(n_dims=3, execution_time=float(t[-1] - t[0]), dt=float(t[1] - t[0]), n_weights_per_dim=N_WEIGHTS)
    dmp.imitate(t - t[0], P_lfd)
    term = SummedCoupling(CouplingTermObstacleAvoidance3D(c, gamma=gamma, beta=beta) for c in centres)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a diverging setting overflows to NaN
        T, Y = dmp.open_loop(coupling_term=term)
    # open_loop's step count comes from a float division (N or N + 1 samples): resample at t.
    Y = np.stack([np.interp(t - t[0], T, Y[:, k]) for k in range(3)], axis=1)
    return Y, (time.perf_counter() - t0, time.process_time() - c0)


# ----------------------------------------------------------------------------- metrics
def metrics(P, P_lfd, query, obstacles, dt) -> dict:
    """Success, clearance, deviation, goal error and jerk of an end-effector path (see the docstring)."""
    if not np.all(np.isfinite(P)):
        return dict(ok=False, nan=True, clr=np.nan, dev=np.nan, goal=np.nan, jerk=np.nan)
    sph = SphereObstacles(obstacles[:, :3], obstacles[:, 3], R_SAFE)
    clear = sph.clearance(interpolate_path(P, SUBSTEPS)[None])[0]
    n_in = int(sph.colliding_waypoints(P[None])[0].sum())
    return dict(
        ok=bool(n_in == 0 and clear.min() >= 0),
        nan=False,
        clr=float(clear.min()),
        dev=float(np.sqrt(np.mean(np.sum((P - P_lfd) ** 2, axis=1)))),
        goal=float(np.linalg.norm(P[-1] - query)),
        jerk=jerk_cost(P, dt),
    )


def oracle_choice(sweep):
    """Index of the per-scene best setting (rule in the module docstring)."""
    ok = [k for k, m in enumerate(sweep) if m["ok"]]
    near = [k for k in ok if sweep[k]["goal"] <= GOAL_TOL]
    if near:
        return min(near, key=lambda k: sweep[k]["dev"])
    if ok:
        return min(ok, key=lambda k: sweep[k]["goal"])
    finite = [k for k, m in enumerate(sweep) if not m["nan"]]
    return max(finite, key=lambda k: sweep[k]["clr"]) if finite else 0


# ----------------------------------------------------------------------------- ours
def our_settings(extra) -> dict:
    """label -> LfdPsoPlanner keyword arguments: the default, a swarm-only row if the default is more."""
    sig = inspect.signature(LfdPsoPlanner.__init__).parameters
    rows = {"ours, default": {}}
    swarm_only = {}
    if sig["optimizer"].default != "pso":
        swarm_only["optimizer"] = "pso"
    if "polish" in sig and sig["polish"].default not in (False, None):
        swarm_only["polish"] = False
    if swarm_only:
        rows["ours, swarm only (" + ", ".join(f"{k}={v!r}" for k, v in swarm_only.items()) + ")"] = swarm_only
    for item in extra or []:
        label, sep, spec = item.partition("=")
        if not sep:
            raise SystemExit(f"--ours takes LABEL='{{json}}', got {item!r}")
        rows[f"ours, {label}"] = json.loads(spec)
    return rows


def run_ours(robot, mpg, query, obstacles, kwargs, P_lfd, dt):
    wall, cpu, p = C.clock(lambda: LfdPsoPlanner(robot, mpg, obstacles, **kwargs).plan(query, seed=0))
    m = metrics(p.ee, P_lfd, query, obstacles, dt)
    m["time"], m["wall"] = cpu, wall
    # Cross-check: our metric should be the planner's own end-effector verdict (noted if not).
    m["agrees"] = m["ok"] == (m["ok"] if p.report.ee is None else p.report.ee.collision_free)
    return m, p


# ----------------------------------------------------------------------------- main
def run_scene(robot, mpg, query, obstacles, ours):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        t, q = mpg.predict(query)
    P_lfd = robot.fk_batch(np.clip(q, robot.lower, robot.upper))
    dt = float(t[1] - t[0])
    res = {LFD: dict(metrics(P_lfd, P_lfd, query, obstacles, dt), time=np.nan, wall=np.nan)}
    paths = {LFD: P_lfd}
    sweep, sweep_paths, settings = [], [], [(g, b) for g in GAMMAS for b in BETAS]
    t_sweep = 0.0
    for g, b in settings:
        Y, dt_roll = coupling_rollout(t, P_lfd, obstacles[:, :3], g, b)
        sweep.append(dict(metrics(Y, P_lfd, query, obstacles, dt), wall=dt_roll[0], time=dt_roll[1], gamma=g, beta=b))
        sweep_paths.append(Y)
        t_sweep += dt_roll[1]
    k_def = next(k for k, s in enumerate(settings) if np.allclose(s, DEFAULT_SETTING))
    k_best = oracle_choice(sweep)
    res[CT_DEFAULT], paths[CT_DEFAULT] = sweep[k_def], sweep_paths[k_def]
    res[CT_ORACLE], paths[CT_ORACLE] = sweep[k_best], sweep_paths[k_best]
    for label, kw in ours.items():
        res[label], plan = run_ours(robot, mpg, query, obstacles, kw, P_lfd, dt)
        paths[label] = plan.ee
    return dict(res=res, paths=paths, sweep=sweep, t_sweep=t_sweep, query=query, obstacles=obstacles)


def summary_rows(scenes, methods):
    rows = []
    for m in methods:
        rs = [s["res"][m] for s in scenes]
        ok = [r for r in rs if r["ok"]]
        rows.append(
            [
                m,
                f"{len(ok)}/{len(rs)}",
                f"{sum(r['goal'] <= GOAL_TOL for r in ok)}/{len(rs)}",
                f"{sum(r['nan'] for r in rs)}",
                C.fmt(np.nanmin([r["clr"] for r in rs]) * 1e3, ".2f"),
                C.fmt(np.nanmedian([r["clr"] for r in rs]) * 1e3, ".2f"),
                C.fmt(np.nanmedian([r["dev"] for r in rs]) * 1e3, ".1f"),
                C.fmt(np.nanmedian([r["goal"] for r in rs]) * 1e3, ".2f"),
                C.fmt(np.nanmax([r["goal"] for r in rs]) * 1e3, ".2f"),
                C.fmt(np.nanmedian([r["jerk"] for r in rs]), ".3g"),
                C.fmt(np.nanmedian([r["time"] for r in rs]) if m != LFD else np.nan, ".3f"),
            ]
        )
    return rows


SUMMARY_HEAD = [
    "method",
    "success (EE clear, 10 sub-steps)",
    f"clear and goal error <= {GOAL_TOL * 1e3:g} mm",
    "NaN",
    "worst min clearance [mm]",
    "median min clearance [mm]",
    "median RMS deviation from LfD [mm]",
    "median goal error [mm]",
    "max goal error [mm]",
    "median jerk [m^2/s^5]",
    "median CPU time [s]",
]


def scene_row(label, r):
    return [
        label,
        C.fmt(r["ok"]),
        C.fmt(r["clr"] * 1e3, ".2f"),
        C.fmt(r["dev"] * 1e3, ".1f"),
        C.fmt(r["goal"] * 1e3, ".2f"),
        C.fmt(r["jerk"], ".3g"),
        C.fmt(r["time"], ".3f"),
    ]


def sweep_stats(sweep) -> dict:
    return dict(
        clear=sum(m["ok"] for m in sweep),
        collide=sum((not m["ok"]) and not m["nan"] for m in sweep),
        nan=sum(m["nan"] for m in sweep),
        goal_miss=sum(m["ok"] and m["goal"] > GOAL_TOL for m in sweep),
        usable=sum(m["ok"] and m["goal"] <= GOAL_TOL for m in sweep),
    )


def plot_paper_scene(scene, out):
    """Every method's path on the paper scene, projected on the planes that show ours and the oracle's detour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs, paths = scene["obstacles"], scene["paths"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    styles = {
        LFD: ("tab:red", "-"),
        CT_DEFAULT: ("tab:orange", "--"),
        CT_ORACLE: ("tab:purple", "-."),
        "ours, default": ("tab:green", "-"),
    }
    for ax, other in zip(axes, ("ours, default", CT_ORACLE)):
        B = projection_basis(paths[LFD], paths[other]) * 100  # cm
        for o in obs:
            ax.add_patch(plt.Circle(tuple(o[:3] @ B), o[3] * 100, color=OBSTACLE_COLOR, alpha=0.25, lw=0))
        for label, P in paths.items():
            color, ls = styles.get(label, ("tab:gray", ":"))
            clr = scene["res"][label]["clr"] * 1e3
            ax.plot(*(P @ B).T, ls, color=color, lw=1.5, label=f"{label} (min clearance {clr:.1f} mm)")
        ax.set_xlabel("along the LfD path [cm]"), ax.set_ylabel("across, the detour [cm]")
        ax.set_aspect("equal", adjustable="datalim"), ax.grid(alpha=0.3)
        who = "ours (default)" if other == "ours, default" else "the coupling-term oracle"
        ax.set_title(f"paper scene, seen across the detour of {who}", fontsize=9)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    return C.save_figure(fig, out, "bench_coupling.png")


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=20, help="random scenes (bench_cartesian's generator and seed)")
    p.add_argument("--ours", nargs="+", metavar="LABEL=JSON", help="extra planner rows: keyword arguments as JSON")
    args = p.parse_args(argv)
    T0 = time.perf_counter()
    import movement_primitives  # noqa: F401  (fail early, with the package's name, if the bench extra is missing)

    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    box = (demos.queries.min(axis=0), demos.queries.max(axis=0))
    n_sc = 3 if args.quick else args.scenes
    rng = np.random.default_rng(args.seed + 1000)  # bench_cartesian's scenes
    cases = [(PAPER_QUERY, PAPER_OBSTACLES)] + [BC.random_scene(robot, mpg, rng, box) for _ in range(n_sc)]
    ours = our_settings(args.ours)
    methods = [LFD, CT_DEFAULT, CT_ORACLE, *ours]
    scenes = [run_scene(robot, mpg, q, obs, ours) for q, obs in cases]
    out = [
        C.header(
            "bench_coupling: LfD-PSO vs the DMP obstacle-avoidance coupling term (movement_primitives)", args.quick
        )
    ]

    out.append(
        f"## 1. Paper scene plus {n_sc} random scenes ({n_sc + 1} in all), end effector, R_safe {R_SAFE * 1e3:g} mm\n"
    )
    out.append(C.table(SUMMARY_HEAD, summary_rows(scenes, methods)))
    st = [sweep_stats(s["sweep"]) for s in scenes]
    best = [(s["res"][CT_ORACLE]["gamma"], s["res"][CT_ORACLE]["beta"]) for s in scenes if s["res"][CT_ORACLE]["ok"]]
    distinct = sorted(set(best))
    out.append(
        f"\nThe oracle row is **not a method a user has**: it picks, per scene, the best of 21 settings with "
        "the scene's own collision check. Its time is that of the one chosen rollout; running the sweep "
        f"took a median {np.median([s['t_sweep'] for s in scenes]):.2f} s of CPU per scene. Over the "
        f"{len(scenes)} scenes the oracle needed {len(distinct)} different settings "
        f"({', '.join(f'gamma {g:.3g}, beta {b:.3g}' for g, b in distinct)}). Per scene, of the 21 settings "
        f"a median {np.median([s['clear'] for s in st]):.0f} were clear "
        f"({np.median([s['usable'] for s in st]):.0f} of them with goal error <= {GOAL_TOL * 1e3:g} mm), "
        f"{np.median([s['collide'] for s in st]):.0f} collided and {np.median([s['nan'] for s in st]):.0f} "
        "diverged to NaN. The coupling term sees the sphere centres as points: it knows no radius and no "
        "R_safe. The planner's time includes its GPR prediction, IK and whole-arm report; the coupling "
        "term's is the DMP fit + rollout on the LfD path already computed. Median wall times (shared "
        "machine): "
        + ", ".join(f"{m} {np.nanmedian([s['res'][m]['wall'] for s in scenes]):.3f} s" for m in methods if m != LFD)
        + ".\n"
    )

    s0 = scenes[0]
    out.append("## 2. Paper scene\n")
    out.append(
        C.table(
            [
                "method",
                "success",
                "min clearance [mm]",
                "RMS deviation [mm]",
                "goal error [mm]",
                "jerk [m^2/s^5]",
                "CPU time [s]",
            ],
            [scene_row(m, s0["res"][m]) for m in methods],
        )
    )
    st0 = st[0]
    out.append(
        f"\nSweep on the paper scene: {st0['clear']}/21 clear ({st0['usable']} with goal error <= "
        f"{GOAL_TOL * 1e3:g} mm), {st0['collide']} collide, {st0['nan']} diverge to NaN; oracle setting gamma "
        f"{s0['res'][CT_ORACLE]['gamma']:.3g}, beta {s0['res'][CT_ORACLE]['beta']:.3g}.\n"
    )
    out.append(
        C.table(
            ["gamma \\ beta", *(f"{b:.3g}" for b in BETAS)],
            [
                [f"{g:.3g}", *(_cell(s0["sweep"][i * len(BETAS) + j]) for j in range(len(BETAS)))]
                for i, g in enumerate(GAMMAS)
            ],
        )
    )
    out.append("\nCell: min clearance / RMS deviation / goal error, mm; `clear` or `HIT`.\n")

    out.append("## 3. Per scene: success (min clearance [mm]), and the oracle's setting\n")
    out.append(
        C.table(
            ["scene", *methods, "oracle gamma, beta"],
            [
                [
                    "paper" if k == 0 else k,
                    *(
                        f"{'ok' if s['res'][m]['ok'] else 'FAIL'} ({C.fmt(s['res'][m]['clr'] * 1e3, '.1f')})"
                        for m in methods
                    ),
                    f"{s['res'][CT_ORACLE]['gamma']:.3g}, {s['res'][CT_ORACLE]['beta']:.3g}",
                ]
                for k, s in enumerate(scenes)
            ],
        )
    )

    disagree = [(k, m) for k, s in enumerate(scenes) for m in ours if not s["res"][m]["agrees"]]
    if disagree:
        out.append(
            f"\n**Note:** this script's end-effector verdict differs from the planner's "
            f"`report.ee.collision_free` in {len(disagree)} case(s): {disagree}.\n"
        )
    if not args.no_png:
        out.append(f"\n![paper scene]({plot_paper_scene(s0, args.out).name})\n")
    n = len(scenes)
    ok = {m: sum(s["res"][m]["ok"] for s in scenes) for m in methods}
    targets = [
        C.Target("ours, default: EE clear (paper + random scenes)", ok["ours, default"], n, ">=", spec="d"),
        C.Target(
            "ours, default vs coupling default: scenes clear, difference",
            ok["ours, default"] - ok[CT_DEFAULT],
            0,
            ">=",
            spec="d",
        ),
    ]
    return C.finish(out, targets, T0, args.out, "bench_coupling")


def _cell(m) -> str:
    if m["nan"]:
        return "NaN"
    return f"{m['clr'] * 1e3:.1f} / {m['dev'] * 1e3:.1f} / {m['goal'] * 1e3:.1f} {'clear' if m['ok'] else 'HIT'}"


if __name__ == "__main__":
    raise SystemExit(main())
