"""example-robot-data arms without a preset: IK of 27 goals +-4 cm around each arm's home.

For every arm: how many goals IK reaches (within 1 um), how many it reports as unreachable (a
stationary point within the joint limits, with the miss in mm) and how many as not converged,
and the reach-sphere margin of the unreachable ones (goal distance from the first joint minus
the largest end-effector distance found by ``Robot.reach``: positive = beyond the arm).

Usage::

    python benchmarks/bench_arms.py
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lfdpso_pin import IKNotConvergedError, Robot, UnreachableError, example_robot_data_dir  # noqa: E402

ARMS = {
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link7"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperMover"),
    "talos left arm": ("talos_data/robots/talos_left_arm.urdf", "gripper_left_joint"),
}


def main() -> None:
    share = example_robot_data_dir()
    print("| arm | nq / nv | reached | unreachable (miss, mm) | not converged | beyond reach sphere (mm) | time (s) |")
    print("|---|---|---|---|---|---|---|")
    for name, (urdf, ee) in ARMS.items():
        robot = Robot.from_urdf(share / "example-robot-data" / "robots" / urdf, ee, package_dirs=[share])
        home = robot.fk(robot.q_ref)
        s = np.linspace(-0.04, 0.04, 3)
        goals = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3) + home
        center, radius = robot.reach()
        ok, misses, beyond, not_conv = 0, [], [], 0
        t0 = time.perf_counter()
        for g in goals:
            try:
                robot.ik(g, posture_gain=0.1 if robot.nv > 3 else 0.0)  # as make_demonstrations does
                ok += 1
            except IKNotConvergedError:
                not_conv += 1
            except UnreachableError as exc:
                misses.append(float(str(exc).split("is ")[-1].split(" mm")[0]))
                beyond.append((np.linalg.norm(g - center) - radius) * 1000)
        dt = time.perf_counter() - t0
        miss = f"{len(misses)} ({min(misses):.3g}-{max(misses):.3g})" if misses else "0"
        far = f"{min(beyond):.3g} to {max(beyond):.3g}" if beyond else "-"
        print(f"| {name} | {robot.nq} / {robot.nv} | {ok}/27 | {miss} | {not_conv} | {far} | {dt:.2f} |")


if __name__ == "__main__":
    main()
