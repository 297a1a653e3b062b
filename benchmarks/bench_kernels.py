"""The compiled kernels (lfdpso_pin.kernels) against Coal: cost per configuration by pair type, and exactness.

Per robot (the Panda's primitive model: 11 capsules, 2 cylinders, 4 spheres once its capsule triples
are fused; the paper arm: 4 cylinders) and obstacle kind (10 obstacles of one kind, 3-10 cm, at random in
the arm's reach), over 1000 random configurations within the joint limits (CPU time, median of 5):

* kernel: ``CompiledGeometry.distances`` (every distance exact, no cap), ``penetration`` at the margin
  (the swarm's term: distances capped at the margin) and ``penetration_gradient`` (the polish's);
* Coal through today's Python path: ``CollisionScene.distances`` (one ``pin.computeDistances`` per
  configuration and obstacle), ``penetration`` (Coal's batched yes/no broad phase, exact distances where
  it flags) and ``penetration_gradient`` (witness points and Pinocchio Jacobians);
* Coal directly: one ``pin.computeDistances`` per configuration over every (link, obstacle) pair (C++
  FK, placements and distances; no Python per pair).

Exactness: the kernel against ``coal.distance`` on the same two shapes, 2000 random poses per pair type
(about a third of them penetrating), the largest difference apart and in penetration.
FK: the kernel's (numba, from ``model.jointPlacements``) against Pinocchio's ``forwardKinematics`` +
``updateGeometryPlacements`` called per configuration from Python, which a kernel fed with Pinocchio's
frames would need. Compile time: a fresh process with an empty numba cache, and one with the cache.

Plans: ``LfdPsoPlanner`` at its defaults on ``bench_planners``' scenes (``harness.make_scenes``, seed 0),
with the fitness's distances (obstacles and the arm's own body pairs) compiled (the default) and with Coal's
(``LFDPSO_PIN_KERNELS=0``), in one
process, alternating scene by scene so that both see the same load: median CPU time per plan
(``time.process_time`` around ``plan()``), median final fitness, plans clear by their own exact check,
and Coal repairs.

Usage::

    python benchmarks/bench_kernels.py [--quick] [--out results/bench] [--no-plans]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import coal
import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
import pinocchio as pin

from lfdpso_pin import load_robot
from lfdpso_pin.kernels import CompiledGeometry, geometry
from lfdpso_pin.kernels.shapes import KIND_NAMES, placement_row, shape_of
from lfdpso_pin.world.collision import Box, Capsule, CollisionScene, Cone, Cylinder, Sphere

MARGIN = 0.01  # m: the penetration margin of the cost rows (the Panda scenes' R_safe)


def _cpu(fn, repeat):
    return C.clock_median(fn, repeat)[1]


def _obstacles(kind, rng, center, reach, n):
    """n obstacles of one kind, 3-10 cm, uniform in a ball of the arm's reach (random orientations)."""
    out = []
    for _ in range(n):
        c = center + reach * rng.uniform(-0.7, 0.7, 3)
        size = rng.uniform(0.03, 0.1)
        R = pin.exp3(rng.normal(size=3))
        if kind == "sphere":
            out.append(Sphere(c, size))
        elif kind == "capsule":
            out.append(Capsule(c - size * R[:, 2], c + size * R[:, 2], 0.5 * size))
        elif kind == "box":
            out.append(Box(c, size * rng.uniform(0.5, 1.0, 3), rotation=R))
        elif kind == "cylinder":
            out.append(Cylinder(c, 0.6 * size, 2 * size, rotation=R))
        else:
            out.append(Cone(c, 0.8 * size, 2 * size, rotation=R))
    return out


def _coal_direct(scene):
    """One pin.computeDistances per configuration over every (link, obstacle) pair."""
    gd = scene.geom_model.createData()
    model, data, gm = scene.model, scene.model.createData(), scene.geom_model

    def run(Q):
        for q in Q:
            pin.computeDistances(model, data, gm, gd, q)

    return run


def _cost_row(name, kind, robot, scene, Q, m, rep):
    """One row of the cost table: the kernel's and Coal's paths on one scene, us per configuration."""
    k = CompiledGeometry.build(scene.model, scene.geom_model, scene.robot_geometry_ids, scene.obstacle_geometry_ids)
    Qc = robot.configuration(Q)
    k.distances(Qc[:2])  # compiled already; first touch of this geometry's tables
    t_kd = _cpu(lambda: k.distances(Qc), rep)
    t_kp = _cpu(lambda: k.penetration(Qc, m), rep)
    t_kg = _cpu(lambda: k.penetration_gradient(Qc, m), rep)
    sub = Qc[: max(len(Qc) // 5, 50)]
    scale = len(Qc) / len(sub)  # the slow Coal rows run on a fifth of the configurations
    coal_scene = scene.with_settings(kernels=False)  # today's path: Coal's broad phase, distances, witness points
    t_cd = _cpu(lambda: coal_scene.distances(sub), 1) * scale
    t_cp = _cpu(lambda: coal_scene.penetration(Qc), rep)
    t_cg = _cpu(lambda: coal_scene.penetration_gradient(sub, m), 1) * scale
    direct = _coal_direct(scene)
    t_dir = _cpu(lambda: direct(sub), 1) * scale
    n_nan = int(np.isnan(k.distances(Qc)).sum())
    us = 1e6 / len(Qc)
    times = [t_kd, t_kp, t_kg, t_cd, t_cp, t_cg, t_dir]
    return [
        name,
        f"10 {kind}s",
        k.describe().split(";")[0].removeprefix("robot: "),
        *(C.fmt(t * us, ".3g") for t in times),
        C.fmt(t_cg / t_kg, ".3g"),
        f"{n_nan}/{Qc.shape[0] * scene.n_obstacles}",
    ]


def cost_rows(quick):
    rows = []
    B = 200 if quick else 1000
    rep = 3 if quick else 5
    for name in ("panda", "paper-arm"):
        robot = load_robot(name)
        center, reach = robot.reach()
        rng = np.random.default_rng(0)
        Q = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi), (B, robot.nv))
        scale = 1.0 if name == "panda" else 0.25  # the paper arm is ~4x smaller
        for kind in ("sphere", "capsule", "box", "cylinder", "cone"):
            obs = _obstacles(kind, rng, center, reach, 10)
            if name == "paper-arm":
                obs = [_scaled(o, scale) for o in obs]
            scene = CollisionScene(robot, obs, r_safe=MARGIN * scale)
            rows.append(_cost_row(name, kind, robot, scene, Q, MARGIN * scale, rep))
            print("  ", " | ".join(rows[-1]), flush=True)
    head = [
        "robot",
        "obstacles",
        "robot shapes",
        "kernel distances [us]",
        "kernel penetration [us]",
        "kernel penetration + gradient [us]",
        "Coal distances, Python path [us]",
        "Coal penetration (broad phase + exact) [us]",
        "Coal penetration_gradient [us]",
        "Coal directly (computeDistances, all pairs) [us]",
        "gradient speed-up",
        "(config, obstacle) left to Coal (GJK overlap)",
    ]
    return C.table(head, rows)


def _scaled(o, s):
    """An obstacle of the Panda's scale brought to the paper arm's (about 4x smaller), around the arm's reach."""
    geom, M = o.to_coal()
    sp = shape_of(geom)
    c = np.asarray(M.translation) * s
    R = np.asarray(M.rotation)
    kind, (a, b, h) = sp
    if KIND_NAMES[kind] == "sphere":
        return Sphere(c, a * s)
    if KIND_NAMES[kind] == "capsule":
        return Capsule(c - b * s * R[:, 2], c + b * s * R[:, 2], a * s)
    if KIND_NAMES[kind] == "box":
        return Box(c, np.array([a, b, h]) * s, rotation=R)
    if KIND_NAMES[kind] == "cylinder":
        return Cylinder(c, a * s, 2 * b * s, rotation=R)
    return Cone(c, a * s, 2 * b * s, rotation=R)


def _random_coal(rng, kind):
    if kind == "sphere":
        return coal.Sphere(rng.uniform(0.01, 0.1))
    if kind == "capsule":
        return coal.Capsule(rng.uniform(0.01, 0.06), rng.uniform(0.04, 0.6))
    if kind == "cylinder":
        return coal.Cylinder(rng.uniform(0.01, 0.1), rng.uniform(0.04, 0.6))
    if kind == "box":
        return coal.Box(*rng.uniform(0.04, 0.6, 3))
    return coal.Cone(rng.uniform(0.02, 0.1), rng.uniform(0.08, 0.6))


def exactness_rows(quick):
    compiled = geometry._compiled()
    n = 300 if quick else 2000
    rows = []
    kinds = ("sphere", "capsule", "cylinder", "box", "cone")
    method = {("sphere", k): "closed form" for k in kinds} | {("capsule", "capsule"): "closed form"}
    for i, ka in enumerate(kinds):
        for kb in kinds[i:]:
            rng = np.random.default_rng(hash((ka, kb)) % 2**32)
            d_k, d_c = [], []
            for _ in range(n):
                g1, g2 = _random_coal(rng, ka), _random_coal(rng, kb)
                M1 = pin.SE3(pin.exp3(rng.normal(size=3) * 2), rng.uniform(-0.02, 0.02, 3))
                M2 = pin.SE3(pin.exp3(rng.normal(size=3) * 2), rng.uniform(-0.2, 0.2, 3))
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                T1 = coal.Transform3s(M1.rotation, M1.translation)
                T2 = coal.Transform3s(M2.rotation, M2.translation)
                coal.distance(g1, T1, g2, T2, req, res)
                d_c.append(res.min_distance)
                out = compiled.pair_batch(
                    np.array([shape_of(g1)[0], shape_of(g2)[0]]),
                    np.array([shape_of(g1)[1], shape_of(g2)[1]]),
                    np.array([[placement_row(M1), placement_row(M2)]]),
                    np.array([0]),
                    np.array([1]),
                )
                d_k.append(out[0, 0])
            d_k, d_c = np.array(d_k), np.array(d_c)
            apart = d_c > 1e-6
            pen = d_c < -1e-6
            m = method.get((ka, kb), "line search" if ka == "capsule" else "GJK")
            diff_pen = np.abs(d_k - d_c)[pen & ~np.isnan(d_k)]
            seen = (d_k[pen] < 0).sum() if m != "GJK" else np.isnan(d_k[pen]).sum()
            rows.append(
                [
                    f"{ka}-{kb}",
                    m,
                    f"{int(apart.sum())}/{int(pen.sum())}",
                    C.fmt(float(np.abs(d_k - d_c)[apart].max()), ".2g"),
                    "no depth (Coal's EPA)" if m == "GJK" else C.fmt(float(diff_pen.max(initial=0.0)), ".2g"),
                    "-" if m == "GJK" else C.fmt(float(np.median(diff_pen)) if diff_pen.size else 0.0, ".2g"),
                    f"{int(seen)}/{int(pen.sum())}",
                ]
            )
    head = [
        "pair",
        "kernel",
        "cases apart / penetrating",
        "max abs diff apart [m]",
        "max abs diff in penetration [m]",
        "median abs diff in penetration [m]",
        "penetration seen (negative, or NaN: to Coal)",
    ]
    note = (
        "Apart, every pair agrees with Coal to Coal's own tolerance (closed forms to rounding; GJK/EPA pairs "
        "of Coal to ~1e-6 relative). In penetration: sphere-cylinder differs where the sphere's centre is "
        "between the caps (Coal's specialized pair reports the radial depth there, the kernel the true, "
        "nearer one); a capsule against a box, cylinder or cone gives the depth of its axis's deepest "
        "point, a lower bound of Coal's EPA depth (equal when one end dips into a face); GJK pairs give no "
        "depth (NaN) and the scene asks Coal."
    )
    return note + "\n\n" + C.table(head, rows)


def _fk_row(name, B):
    robot = load_robot(name)
    scene = CollisionScene(robot, [Sphere([5.0, 5.0, 5.0], 0.01)])
    k = CompiledGeometry.build(scene.model, scene.geom_model, scene.robot_geometry_ids, scene.obstacle_geometry_ids)
    Q = robot.configuration(np.random.default_rng(0).uniform(robot.lower, robot.upper, (B, robot.nv)))
    t_k = _cpu(lambda: k.placements(Q), 5)
    model, data, gm = robot.model, robot.model.createData(), scene.geom_model
    gd = gm.createData()
    ids = scene.robot_geometry_ids

    def pin_fk():
        for q in Q:
            pin.forwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, gm, gd)

    def pin_fk_read():
        out = np.empty((len(Q), len(ids), 12))
        for b, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, gm, gd)
            for i, g in enumerate(ids):
                M = gd.oMg[g]
                out[b, i, :9] = M.rotation.ravel()
                out[b, i, 9:] = M.translation
        return out

    us = 1e6 / B
    return [name, *(C.fmt(t * us, ".3g") for t in (t_k, _cpu(pin_fk, 3), _cpu(pin_fk_read, 1)))]


def fk_rows(quick):
    B = 500 if quick else 2000
    rows = [_fk_row(name, B) for name in ("panda", "paper-arm")]
    head = [
        "robot",
        "kernel FK + shape placements [us/config]",
        "Pinocchio forwardKinematics + updateGeometryPlacements [us]",
        "the same + reading oMg into an array (what a kernel fed by Pinocchio needs) [us]",
    ]
    return C.table(head, rows)


def _plan_once(robot, mpg, sc, space, kernels):
    import warnings

    from lfdpso_pin import LfdPsoPlanner
    from lfdpso_pin.errors import ExtrapolationWarning

    os.environ["LFDPSO_PIN_KERNELS"] = "1" if kernels else "0"  # read when the planner builds its scene
    try:
        planner = LfdPsoPlanner(robot, mpg, sc.obstacles, space=space, r_safe=sc.r_safe)
    finally:
        os.environ.pop("LFDPSO_PIN_KERNELS")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        cpu, plan = C.clock(lambda: planner.plan(sc.query, seed=0))[1:]
    rep = plan.report
    clear = plan.collision_free if space == "joint" else rep.ee.collision_free
    return cpu, rep.fitness.final, bool(clear), rep.fitness.coal_repairs or 0, rep.planner.fitness_distances


def plan_rows(quick):
    rows = []
    n = 3 if quick else 20
    for name, space in (("panda", "joint"), ("paper-arm", "joint"), ("paper-arm", "cartesian")):
        robot, _, mpg = C.learned(name)
        scenes = C.make_scenes(robot, mpg, n, 0)
        res = {True: [], False: []}
        for sc in scenes:
            for kernels in (True, False):
                res[kernels].append(_plan_once(robot, mpg, sc, space, kernels))
        for kernels in (True, False):
            r = res[kernels]
            rows.append(
                [
                    name,
                    space,
                    "compiled" if kernels else "Coal",
                    r[0][4] or "-",
                    C.fmt(1000 * float(np.median([x[0] for x in r])), ".3g"),
                    C.fmt(float(np.median([x[1] for x in r])), ".4g"),
                    f"{sum(x[2] for x in r)}/{len(r)}",
                    str(sum(x[3] for x in r)),
                ]
            )
        ratio = [a[1] / b[1] for a, b in zip(res[True], res[False])]
        rows.append(
            [
                name,
                space,
                "per-scene fitness ratio compiled / Coal",
                "",
                "",
                C.fmt(float(np.median(ratio)), ".4f") + f" (worst {max(ratio):.4f})",
                "",
                "",
            ]
        )
        print("  ", name, space, "done", flush=True)
    head = [
        "robot",
        "space",
        "fitness distances",
        "scene's fitness path",
        "median plan CPU [ms]",
        "median final fitness",
        "clear",
        "Coal repairs",
    ]
    return C.table(head, rows)


def compile_rows():
    code = (
        "import time; t=time.process_time(); from lfdpso_pin.kernels import warm_up; s=warm_up(); "
        "print(f'{s:.3f} {time.process_time()-t:.3f}')"
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, env in (
            ("cold (empty numba cache)", dict(os.environ, NUMBA_CACHE_DIR=tmp)),
            ("warm (cache on disk)", dict(os.environ, NUMBA_CACHE_DIR=tmp)),
        ):
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            warm, total = out.stdout.split()
            rows.append([label, warm, total])
    head = ["first use", "warm_up() CPU [s]", "import + warm_up CPU [s]"]
    return C.table(head, rows)


def main(argv=None):
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--no-plans", action="store_true", help="skip the planner rows")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    parts = [C.header("Compiled kernels vs Coal (bench_kernels)", args.quick)]
    print("compile ...", flush=True)
    parts += ["## First use: compile or load\n", compile_rows(), ""]
    geometry.warm_up()
    print("cost ...", flush=True)
    parts += [
        "## Cost per configuration (CPU, median)\n",
        f"1000 random configurations within the joint limits (200 with --quick), margin {MARGIN * 100:g} cm "
        "(paper arm: scene scaled by 1/4).\n",
        cost_rows(args.quick),
        "",
    ]
    print("exactness ...", flush=True)
    parts += ["## Exactness against Coal (coal.distance on the same shapes)\n", exactness_rows(args.quick), ""]
    print("FK ...", flush=True)
    parts += ["## Forward kinematics: compiled vs Pinocchio from Python\n", fk_rows(args.quick), ""]
    if not args.no_plans:
        print("plans ...", flush=True)
        parts += [
            "## Plans: compiled vs Coal distances in the fitness (CPU per plan)\n",
            "Cartesian space: the fitness checks end-effector points against spheres (no arm distances), so only "
            "the plan's whole-arm report could change.\n",
            plan_rows(args.quick),
            "",
        ]
    parts.append(f"Total wall time {time.perf_counter() - t0:.0f} s.")
    md = "\n".join(parts)
    print(md)
    print(f"wrote {C.write(args.out, 'bench_kernels', md)}")


if __name__ == "__main__":
    main()
