"""Foundation figures of learning from demonstration: DMP fit, MPG/RTG generalization, timing.

For each robot (paper-arm, then panda unless ``--robots paper-arm``):

1. DMP fit of each of the 75 min-jerk demonstrations: one DMP per demo, fitted and rolled out,
   max joint error against the demo (target <= 1e-3 rad). Fitted with the demos' analytic
   derivatives (what MPG does) and, for information, with spline derivatives.
2. Generalization, final end-effector error ``|FK(q_pred[-1]) - query|`` (target <= 1 mm max):
   * leave-one-out over the 75 grid goals (fit on 74, predict the held-out goal), split into
     interior goals, boundary goals that stay inside the convex hull of the other 74 (faces and
     edges of the grid) and the 8 corners (outside that hull: true extrapolation);
   * random goals uniform in the grid box, ground truth = the min-jerk demo to that goal
     (``make_demonstrations(robot, goals)``): also RMS joint and RMS end-effector error of the
     whole trajectory.
3. Time to fit 75 demos (target <= 2 s, median of 5) and to predict one query (<= 5 ms, median
   of 200).

Usage::

    python benchmarks/bench_lfd.py [--quick] [--out results/bench] [--robots paper-arm panda]

Writes ``bench_lfd.md`` and ``bench_lfd_<robot>.png`` (CDF of the final end-effector errors).
"""

from __future__ import annotations

import time
import warnings

# harness first: it pins BLAS threads before numpy is imported.
import harness as C
import numpy as np

from lfdpso_pin import DMP, MPG, RTG, ExtrapolationWarning, load_robot, make_demonstrations
from lfdpso_pin.demonstrations import Demonstrations

METHODS = {"MPG": MPG, "RTG": RTG}


def _subset(demos: Demonstrations, idx) -> Demonstrations:
    return Demonstrations(demos.queries[idx], demos.t, demos.q[idx], demos.qd[idx], demos.qdd[idx])


def dmp_fit_errors(demos: Demonstrations) -> dict:
    """Max |rollout - demo| per demo, with analytic and with spline derivatives."""
    out = {"analytic": [], "spline": []}
    for k in range(len(demos)):
        for mode in out:
            dmp = DMP()
            if mode == "analytic":
                dmp.fit(demos.t, demos.q[k], demos.qd[k], demos.qdd[k])
            else:
                dmp.fit(demos.t, demos.q[k])
            _, y = dmp.rollout()
            out[mode].append(np.abs(y - demos.q[k]).max())
    return {k: np.array(v) for k, v in out.items()}


def _traj_errors(robot, q_pred, q_true, goals) -> dict:
    """Final EE error vs the query, RMS joint error and RMS EE error vs the ground-truth demos."""
    B, N, nq = q_pred.shape
    ee_p = robot.fk_batch(q_pred.reshape(-1, nq)).reshape(B, N, 3)
    out = {"final_ee": np.linalg.norm(ee_p[:, -1] - goals, axis=1)}
    if q_true is not None:
        ee_t = robot.fk_batch(q_true.reshape(-1, nq)).reshape(B, N, 3)
        out["rms_q"] = np.sqrt(((q_pred - q_true) ** 2).mean(axis=(1, 2)))
        out["rms_ee"] = np.sqrt((np.linalg.norm(ee_p - ee_t, axis=2) ** 2).mean(axis=1))
    return out


def grid_class(queries: np.ndarray) -> np.ndarray:
    """'interior', 'boundary' (face/edge: inside the hull of the others) or 'corner' per grid goal."""
    lo, hi = queries.min(axis=0), queries.max(axis=0)
    on_face = np.isclose(queries, lo) | np.isclose(queries, hi)
    n = on_face.sum(axis=1)
    return np.where(n == 0, "interior", np.where(n == 3, "corner", "boundary"))


def leave_one_out(robot, demos: Demonstrations, held: np.ndarray) -> dict:
    res = {m: {"final_ee": [], "rms_q": [], "rms_ee": []} for m in METHODS}
    M = len(demos)
    for i in held:
        keep = np.delete(np.arange(M), i)
        train = _subset(demos, keep)
        for name, cls in METHODS.items():
            gen = cls().fit(train.queries, train)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExtrapolationWarning)
                _, q = gen.predict(demos.queries[i])
            e = _traj_errors(robot, q[None], demos.q[i][None], demos.queries[i][None])
            for k, v in e.items():
                res[name][k].append(float(v[0]))
    return {m: {k: np.array(v) for k, v in d.items()} for m, d in res.items()}


def random_goals(robot, demos: Demonstrations, n: int, rng) -> tuple[dict, np.ndarray]:
    lo, hi = demos.queries.min(axis=0), demos.queries.max(axis=0)
    goals = rng.uniform(lo, hi, size=(n, 3))
    truth = make_demonstrations(robot, goals)
    res = {}
    for name, cls in METHODS.items():
        gen = cls().fit(demos.queries, demos)
        _, q = gen.predict_batch(goals)
        res[name] = _traj_errors(robot, q, truth.q, goals)
    return res, goals


def timings(demos: Demonstrations, goals: np.ndarray, n_fit: int, n_pred: int) -> dict:
    out = {}
    for name, cls in METHODS.items():
        w_fit, c_fit, gens = C.clock_median(lambda cls=cls: cls().fit(demos.queries, demos), n_fit)
        it = iter(np.resize(goals, (n_pred, 3)))
        w_pred, c_pred, _ = C.clock_median(lambda g=gens[-1], it=it: g.predict(next(it)), n_pred)
        out[name] = {"fit_s": w_fit, "fit_cpu": c_fit, "predict_s": w_pred, "predict_cpu": c_pred}
    return out


def _stats_row(label, method, arr, scale=1e3, spec=".3g"):
    return [label, method, len(arr), C.fmt(np.median(arr) * scale, spec), C.fmt(np.max(arr) * scale, spec)]


def run_robot(robot_name: str, args, rng) -> tuple[str, list[C.Target], dict]:
    robot = load_robot(robot_name)
    demos = make_demonstrations(robot)
    M = len(demos)
    cls = grid_class(demos.queries)
    t0 = time.perf_counter()

    dmp = dmp_fit_errors(demos)
    if args.quick:  # one goal of each class
        held = np.concatenate([np.flatnonzero(cls == c)[:1] for c in ("interior", "boundary", "corner")])
    else:
        held = np.arange(M)
    loo = leave_one_out(robot, demos, held)
    n_rand = 10 if args.quick else args.n_random
    rand, goals = random_goals(robot, demos, n_rand, rng)
    n_fit, n_pred = (1, 20) if args.quick else (5, 200)
    tim = timings(demos, goals, n_fit, n_pred)
    elapsed = time.perf_counter() - t0

    lines = [
        (
            f"## {robot_name} (nq = {robot.nq}, {M} demos of {len(demos.t)} samples, goal box "
            f"{np.round(demos.queries.min(0), 3).tolist()} - {np.round(demos.queries.max(0), 3).tolist()} m)\n"
        )
    ]
    lines.append("### DMP fit + rollout of each demo (max |q_rollout - q_demo| over samples and joints)\n")
    lines.append(
        C.table(
            ["derivatives", "demos", "median [rad]", "max [rad]"],
            [[k, len(v), C.fmt(np.median(v)), C.fmt(np.max(v))] for k, v in dmp.items()],
        )
    )
    lines.append(
        "\n`analytic` = the demos' min-jerk qd, qdd (what MPG.fit uses); `spline` = DMP.fit(t, q) "
        "with derivatives from a quintic spline.\n"
    )

    lines.append("### Generalization: final end-effector error |FK(q_pred[-1]) - query| [mm]\n")
    rows = []
    held_cls = cls[held]
    for name in METHODS:
        fe = loo[name]["final_ee"]
        rows.append(_stats_row("LOO, all", name, fe))
        for c in ("interior", "boundary", "corner"):
            sel = held_cls == c
            if sel.any():
                rows.append(_stats_row(f"LOO, {c}", name, fe[sel]))
        rows.append(_stats_row("random in box", name, rand[name]["final_ee"]))
    lines.append(C.table(["goals", "method", "n", "median [mm]", "max [mm]"], rows))
    lines.append(
        "\nLOO: fit on the other 74 demos. `boundary` = held-out goal on a face or edge of the "
        "grid (still inside the convex hull of the other 74); `corner` = outside that hull "
        "(extrapolation). The axis-aligned training box does not shrink when one grid goal is "
        "held out, so the library's ExtrapolationWarning never fires here (suppressed anyway).\n"
    )

    lines.append("### Generalization: whole trajectory against the ground-truth min-jerk demo\n")
    rows = []
    for name in METHODS:
        for label, d in (("LOO, all", loo[name]), ("random in box", rand[name])):
            rows.append(
                [
                    label,
                    name,
                    len(d["rms_q"]),
                    C.fmt(np.median(d["rms_q"]) * 1e3),
                    C.fmt(np.max(d["rms_q"]) * 1e3),
                    C.fmt(np.median(d["rms_ee"]) * 1e3),
                    C.fmt(np.max(d["rms_ee"]) * 1e3),
                ]
            )
    lines.append(
        C.table(
            [
                "goals",
                "method",
                "n",
                "RMS joint median [mrad]",
                "RMS joint max [mrad]",
                "RMS EE median [mm]",
                "RMS EE max [mm]",
            ],
            rows,
        )
    )
    lines.append("\n### Timing\n")
    lines.append(
        C.table(
            [
                "method",
                f"fit {M} demos, median of {n_fit}: wall [s]",
                "CPU [s]",
                f"predict one query, median of {n_pred}: wall [ms]",
                "CPU [ms]",
            ],
            [
                [n, C.fmt(v["fit_s"]), C.fmt(v["fit_cpu"]), C.fmt(v["predict_s"] * 1e3), C.fmt(v["predict_cpu"] * 1e3)]
                for n, v in tim.items()
            ],
        )
    )
    lines.append(
        "\nFit = DMP fits of all demos + GPR marginal-likelihood search (+ LWR data for RTG); predict = "
        "GPR (and LWR) + DMP rollout of one query. Wall time includes waiting for a core on the shared "
        "machine.\n"
    )
    lines.append(f"\n(section took {elapsed:.1f} s)\n")

    targets = [C.Target(f"{robot_name} DMP fit max joint error", float(dmp["analytic"].max()), 1e-3, unit="rad")]
    for name in METHODS:
        sel = held_cls == "interior"
        targets.append(
            C.Target(
                f"{robot_name} {name} max final EE error, {n_rand} random goals",
                float(rand[name]["final_ee"].max() * 1e3),
                1.0,
                unit="mm",
            )
        )
        if sel.any():
            targets.append(
                C.Target(
                    f"{robot_name} {name} max final EE error, LOO interior",
                    float(loo[name]["final_ee"][sel].max() * 1e3),
                    1.0,
                    unit="mm",
                )
            )
        targets.append(
            C.Target(
                f"{robot_name} {name} max final EE error, LOO all (incl. extrapolation)",
                float(loo[name]["final_ee"].max() * 1e3),
                1.0,
                unit="mm",
            )
        )
        targets.append(C.Target(f"{robot_name} {name} fit time (wall)", tim[name]["fit_s"], 2.0, unit="s"))
        targets.append(
            C.Target(f"{robot_name} {name} predict time (wall)", tim[name]["predict_s"] * 1e3, 5.0, unit="ms")
        )
    data = {"loo": loo, "rand": rand, "held_cls": held_cls}
    return "\n".join(lines), targets, data


def plot(robot_name, data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, ls in (("MPG", "-"), ("RTG", "--")):
        for label, arr, col in (
            ("LOO", data["loo"][name]["final_ee"], "C0"),
            ("random", data["rand"][name]["final_ee"], "C1"),
        ):
            x = np.sort(arr) * 1e3
            ax.step(x, np.arange(1, len(x) + 1) / len(x), ls, color=col, where="post", label=f"{name}, {label}")
    ax.axvline(1.0, color="k", lw=0.8, ls=":", label="target 1 mm")
    ax.set_xscale("log")
    ax.set_xlabel("final end-effector error [mm]")
    ax.set_ylabel("fraction of goals")
    ax.set_title(f"{robot_name}: generalization error (CDF)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=["paper-arm", "panda"])
    p.add_argument("--n-random", type=int, default=200, help="random goals in the box (full mode)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    parts, targets = [C.header("bench_lfd: DMP fit, MPG/RTG generalization, timing", args.quick)], []
    for name in args.robots:
        text, tg, data = run_robot(name, args, rng)
        parts.append(text)
        targets += tg
        if not args.no_png:
            png = C.Path(args.out) / f"bench_lfd_{name}.png"
            png.parent.mkdir(parents=True, exist_ok=True)
            plot(name, data, png)
            parts.append(f"![{name}]({png.name})\n")
    return C.finish(parts, targets, t0, args.out, "bench_lfd")


if __name__ == "__main__":
    raise SystemExit(main())
