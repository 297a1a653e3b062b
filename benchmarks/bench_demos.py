"""Learning from recorded demonstrations: leave-one-out goal error, learned durations, fit time.

Recordings are simulated as a user's recording script would write them: for goals uniform in a
30 cm cube around the end effector's home position, a minimum-jerk motion home -> IK(goal) whose
duration follows a law of the distance (1 s at the home, 2.5 s at the farthest goal) with 3 %
human jitter, sampled at a random rate of 50-200 Hz from a random clock start, with 0.5 mrad
Gaussian noise on every joint, written to one CSV file per demonstration (columns shuffled).

Targets (issue #16):

* leave-one-out goal error <= 2 mm (median): each recording's query predicted from the others;
* learned duration within 10 % of the law the demonstrations follow, at 100 held-out queries
  uniform in the cube (median, and every one: split into those inside the convex hull of the 40
  recorded queries, interpolation, and those outside it, extrapolation);
* fitting 40 demonstrations <= 5 s (reading the CSV files + MPG fit; the leave-one-out report of
  ``lfdpso-pin fit`` is timed apart).

Usage::

    python benchmarks/bench_demos.py [--quick] [--robots panda xarm7] [--demos 40] [--seed 0]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: a second BLAS thread only contends

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from harness import report_to  # noqa: E402
from scipy.spatial import Delaunay  # noqa: E402

from lfdpso_pin import MPG, RTG, ExtrapolationWarning, Robot, UnreachableError, load_robot  # noqa: E402
from lfdpso_pin.demonstrations import dof_names, fit_report, load_demonstrations  # noqa: E402
from lfdpso_pin.robot import example_robot_data_dir  # noqa: E402

NOISE = 5e-4
HALF = 0.15


def robot_named(name: str) -> Robot:
    if name == "xarm7":  # no preset: the URDF of example-robot-data, an elbow-bent home
        share = example_robot_data_dir()
        return Robot.from_urdf(
            share / "example-robot-data/robots/xarm_description/urdf/xarm7.urdf",
            "link7",
            package_dirs=[share],
            q_ref=[0.0, -0.3, 0.0, 0.9, 0.0, 1.2, 0.0],
        )
    return load_robot(name)


def reachable_goals(robot, n, rng):
    """Goals uniform in the cube, with their IK from the home (one branch: no random restarts)."""
    home = robot.fk(robot.q_ref)
    goals, configs = [], []
    while len(goals) < n:
        g = home + rng.uniform(-HALF, HALF, 3)
        try:
            configs.append(robot.ik(g, robot.q_ref, tol=1e-5, posture_gain=0.1, restarts=0))
        except UnreachableError:
            continue
        goals.append(g)
    return np.array(goals), np.array(configs)


def law(robot, goals):
    """The durations the demonstrator follows (s): 1 s at the home, 2.5 s at the cube's corner."""
    d = np.linalg.norm(np.asarray(goals) - robot.fk(robot.q_ref), axis=-1)
    return 1.0 + 1.5 * d / (HALF * np.sqrt(3))


def min_jerk(q0, q1, T, t):
    u = np.clip(t / T, 0, 1)[:, None]
    return q0 + (q1 - q0) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def record(robot, configs, durations, rng, folder: Path) -> list[Path]:
    names = dof_names(robot)
    paths = []
    for k, (q1, T) in enumerate(zip(configs, durations)):
        rate = rng.uniform(50, 200)
        t = np.arange(int(T * rate) + 1) / rate
        q = min_jerk(robot.q_ref, q1, T, t) + rng.normal(0, NOISE, (len(t), len(names)))
        order = rng.permutation(len(names))
        path = folder / f"demo_{k:03d}.csv"
        np.savetxt(
            path,
            np.column_stack([rng.uniform(0, 1e4) + t, q[:, order]]),
            delimiter=",",
            comments="",
            header="t," + ",".join(names[j] for j in order),
            fmt="%.9f",
        )
        paths.append(path)
    return paths


def run(robot_name, m, seed, repeat):
    rng = np.random.default_rng(seed)
    robot = robot_named(robot_name)
    goals, configs = reachable_goals(robot, m, rng)
    durations = law(robot, goals) * (1 + 0.03 * rng.standard_normal(m))
    held_goals, held_configs = reachable_goals(robot, 100, rng)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = record(robot, configs, durations, rng, Path(tmp))
        for cls in (MPG, RTG):
            walls = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                demos = load_demonstrations(paths, robot)
                model = cls().fit(None, demos)
                walls.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            rep = fit_report(model, demos, robot)
            t_loo = time.perf_counter() - t0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExtrapolationWarning)  # a few held-out goals sit on the cube's edge
                t, q = model.predict_batch(held_goals)
            tau_err = np.abs(t[:, -1] / law(robot, held_goals) - 1)
            # Interpolation (inside the convex hull of the recorded queries) vs extrapolation.
            inside = Delaunay(demos.queries).find_simplex(held_goals) >= 0
            goal_err = np.linalg.norm(robot.fk_batch(q[:, -1]) - held_goals, axis=1)
            ref = np.array(
                [min_jerk(robot.q_ref, c, T, tk) for c, T, tk in zip(held_configs, law(robot, held_goals), t)]
            )
            rows.append(
                dict(
                    robot=robot.name,
                    method=cls.__name__,
                    m=m,
                    dur=f"{durations.min():.2f}-{durations.max():.2f}",
                    samples=f"{rep['n_samples'].min()}-{rep['n_samples'].max()}",
                    fit_err=np.median(rep["fit_error_rad"]) * 1e3,
                    loo_med=np.median(rep["loo_goal_error_m"]) * 1e3,
                    loo_max=rep["loo_goal_error_m"].max() * 1e3,
                    loo_tau=np.median(rep["loo_duration_error"]) * 100,
                    held_goal=np.median(goal_err) * 1e3,
                    held_tau_med=np.median(tau_err) * 100,
                    held_tau_max=tau_err.max() * 100,
                    held_tau_95=np.percentile(tau_err, 95) * 100,
                    held_tau_in=f"{tau_err[inside].max() * 100:.2f} ({inside.sum()})",
                    held_tau_out=f"{tau_err[~inside].max() * 100:.2f} ({(~inside).sum()})",
                    held_tau_in_max=tau_err[inside].max() * 100,
                    traj_rms=np.sqrt(np.mean((q - ref) ** 2)) * 1e3,
                    t_fit=float(np.median(walls)),
                    t_loo=t_loo,
                )
            )
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=["panda", "xarm7"])
    p.add_argument("--demos", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeat", type=int, default=3, help="fit timings: median of this many")
    p.add_argument("--quick", action="store_true", help="one robot, 20 demos, one timing")
    p.add_argument("--out", default=None, help="also write the report to OUT/bench_demos.md")
    args = p.parse_args(argv)
    with report_to(args.out, "bench_demos"):
        _report(args)


def _report(args):
    if args.quick:
        args.robots, args.demos, args.repeat = args.robots[:1], 20, 1
    rows = []
    for name in args.robots:
        rows += run(name, args.demos, args.seed, args.repeat)
    cols = [
        ("robot", "robot", "{}"),
        ("method", "method", "{}"),
        ("m", "demos", "{}"),
        ("dur", "durations s", "{}"),
        ("samples", "samples", "{}"),
        ("fit_err", "DMP fit err mrad (med)", "{:.2f}"),
        ("loo_med", "LOO goal mm (med)", "{:.2f}"),
        ("loo_max", "LOO goal mm (max)", "{:.2f}"),
        ("loo_tau", "LOO tau % (med)", "{:.2f}"),
        ("held_goal", "held-out goal mm (med)", "{:.2f}"),
        ("held_tau_med", "held-out tau vs law % (med)", "{:.2f}"),
        ("held_tau_95", "held-out tau vs law % (95th)", "{:.2f}"),
        ("held_tau_max", "held-out tau vs law % (max)", "{:.2f}"),
        ("held_tau_in", "max % inside hull (n)", "{}"),
        ("held_tau_out", "max % outside hull (n)", "{}"),
        ("traj_rms", "held-out traj RMS mrad", "{:.2f}"),
        ("t_fit", "read+fit s (med)", "{:.2f}"),
        ("t_loo", "LOO report s", "{:.2f}"),
    ]
    print("| " + " | ".join(c[1] for c in cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(fmt.format(r[k]) for k, _, fmt in cols) + " |")
    mpg = [r for r in rows if r["method"] == "MPG"]
    checks = [
        ("LOO goal error <= 2 mm (median), MPG", max(r["loo_med"] for r in mpg) <= 2.0),
        ("learned duration within 10 % of the law (held-out, median), MPG", max(r["held_tau_med"] for r in mpg) <= 10),
        (
            "learned duration within 10 % of the law (held-out, every query inside the recorded queries' hull), MPG",
            max(r["held_tau_in_max"] for r in mpg) <= 10,
        ),
        (
            "learned duration within 10 % of the law (held-out, every query, extrapolation included), MPG",
            max(r["held_tau_max"] for r in mpg) <= 10,
        ),
        (f"reading + fitting {args.demos} demonstrations <= 5 s", max(r["t_fit"] for r in rows) <= 5.0),
    ]
    print()
    for text, ok in checks:
        print(f"{'MET ' if ok else 'MISS'} {text}")


if __name__ == "__main__":
    main()
