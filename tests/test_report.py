"""The typed plan report: read through attributes, flat keys deprecated for one release, old plan files load.

The files in tests/data were written by release 0.1.0 (the flat dict report) with
``LfdPsoPlanner(...).plan(...).save(...)``: the paper arm in Cartesian and joint space on the paper's scene,
and the Panda through a wall (the global search's stages and candidates).
"""

import json
import operator
import re
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import LfdPsoPlanner, Plan, PlanReport
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY
from lfdpso_pin.planning.report import SearchReport, StageReport

DATA = Path(__file__).parent / "data"
OLD_FILES = sorted(DATA.glob("plan_0.1.0_*.npz"))


@pytest.fixture(scope="module")
def plans(arm, mpg):
    """A Cartesian and a joint-space plan of the paper scene, planned with every DeprecationWarning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        return {
            space: LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space=space).plan(PAPER_QUERY, seed=0)
            for space in ("cartesian", "joint")
        }


def _fk(robot, q) -> np.ndarray:
    """The end-effector position of configuration q by Pinocchio, on a Data of its own."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return data.oMf[robot.ee_frame_id].translation.copy()


def _ee_clearance(P, spheres, substeps=10) -> float:
    """Smallest d - R of the end-effector path to the spheres, at the waypoints and ``substeps`` linear sub-steps
    inserted between each two."""
    s = np.linspace(0.0, 1.0, substeps + 2)[:-1]
    dense = np.vstack([(P[:-1, None] + s[None, :, None] * (P[1:] - P[:-1])[:, None]).reshape(-1, 3), P[-1:]])
    return float((np.linalg.norm(dense[:, None] - spheres[None, :, :3], axis=2) - spheres[:, 3]).min())


def test_the_library_reads_the_report_through_attributes(plans, arm, tmp_path):
    """Plan, save, load, summarize and record with DeprecationWarning an error: nothing in the library reads
    a flat key. The attributes hold what independent computations give."""
    from lfdpso_pin.app.batch import BatchResult
    from lfdpso_pin.cli import summary
    from lfdpso_pin.viz.page import _verdict_lines
    from lfdpso_pin.viz.plot import _clearance_text

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for space, plan in plans.items():
            r = plan.report
            assert isinstance(r, PlanReport) and r.planner.space == space
            assert r.success is plan.success is True and r.collision_free is plan.collision_free
            assert plan.failures == [] and "SUCCESS" in repr(plan) and summary(plan).startswith("SUCCESS")
            assert BatchResult("a", "ok", plan=plan).record()["fitness_final"] == r.fitness.final
            assert _verdict_lines(r) and _clearance_text(plan, [(plan.ee, 0, "plan")])
            loaded = Plan.load(plan.save(tmp_path / f"{space}.npz"))
            assert loaded.report == r and loaded.success
            # independent references: Pinocchio FK for the goal, analytic sphere distances for the end effector
            assert r.goal.position_error_m == pytest.approx(
                np.linalg.norm(_fk(arm, plan.q[-1]) - PAPER_QUERY), abs=1e-12
            )
            assert r.goal.error_m == pytest.approx(np.linalg.norm(plan.ee[-1] - PAPER_QUERY), abs=1e-15)
            assert r.ee.min_clearance_m == pytest.approx(_ee_clearance(plan.ee, PAPER_OBSTACLES), abs=1e-12)
            assert r.ee.collision_free == (r.ee.min_clearance_m >= 0 and r.ee.colliding_waypoints == 0)
            assert r.fitness.final == plan.fitness[-1] and r.fitness.final < r.fitness.initial
            assert all(isinstance(s, StageReport) for s in r.stages)
            assert [s.stage for s in r.stages] == ["lfd", "swarm", "polish"] and r.result_stage == "polish"
            assert r.fitness.n_evaluations == sum(s.n_evaluations for s in r.stages)
            assert r.timing.wall_time_s >= r.timing.optimizer_time_s > 0 and r.search is None
            assert r.obstacles == [{"type": "Sphere", "center": list(o[:3]), "radius": o[3]} for o in PAPER_OBSTACLES]
    assert plans["joint"].report.arm.collision_free and plans["joint"].report.ee.ik_max_error_m is None
    assert plans["cartesian"].report.ee.ik_max_error_m < 1e-4


def test_the_report_is_frozen(plans):
    r = plans["joint"].report
    with pytest.raises(AttributeError):
        r.success = False
    with pytest.raises(TypeError, match="read-only.*dataclasses.replace.*plan.report.arm.min_distance_m"):
        r["arm_min_distance_m"] = 0.0


# The attribute that each flat key names, written out here (not read from the report module's table).
RENAMED = {
    "arm_min_distance_m": "arm.min_distance_m",
    "arm_collision_free": "arm.collision_free",
    "ee_collision_free": "ee.collision_free",
    "ee_min_clearance_m": "ee.min_clearance_m",
    "goal_position_error_m": "goal.position_error_m",
    "goal_orientation_error_rad": "goal.orientation_error_rad",
    "goal": "goal.target",
    "goal_ik": "goal.ik",
    "position_tol": "goal.position_tol",
    "fitness_final": "fitness.final",
    "paper_fitness_initial": "fitness.paper_initial",
    "terms_final": "fitness.terms_final",
    "n_evaluations": "fitness.n_evaluations",
    "wall_time_s": "timing.wall_time_s",
    "space": "planner.space",
    "r_safe": "planner.r_safe",
    "polish": "planner.polish",
    "result_stage": "result_stage",
    "collision_free": "collision_free",
    "success": "success",
}


def _json(value):
    return (
        value.to_dict()
        if hasattr(value, "to_dict")
        else [_json(v) for v in value]
        if isinstance(value, tuple)
        else value
    )


@pytest.mark.parametrize("space", ["cartesian", "joint"])
def test_a_flat_key_read_warns_naming_the_attribute_and_returns_its_value(plans, space):
    r = plans[space].report
    flat = r.to_dict()
    assert set(RENAMED) <= set(flat)
    for key, value in flat.items():
        with pytest.warns(DeprecationWarning, match=r"plan\.report\[.*\] is deprecated.*read plan\.report\.") as w:
            got = r[key]
        assert got == value, key
        assert w[0].filename == __file__  # the warning points at the reader's line, not the library's
        path = re.search(r"read plan\.report\.(\S+)", str(w[0].message)).group(1)
        if key in RENAMED:
            assert path == RENAMED[key], key
        assert _json(operator.attrgetter(path)(r)) == value, key
    assert r.stages[2].to_dict() == flat["stages"][2]  # nested records keep their JSON keys as attributes
    with pytest.warns(DeprecationWarning, match=r"read plan\.report\.goal\.position_error_m"):
        assert r.get("goal_position_error_m") == r.goal.position_error_m
    with pytest.warns(DeprecationWarning, match="is deprecated"):
        assert r.get("no such key", 5) == 5
    with pytest.warns(DeprecationWarning, match=r"read plan\.report\.arm\.collision_free"):
        assert "arm_collision_free" in r
    with pytest.warns(DeprecationWarning, match="keys"):
        assert list(r.keys()) == list(flat)
    with pytest.warns(DeprecationWarning), pytest.raises(KeyError):
        r["no such key"]


@pytest.mark.parametrize("path", OLD_FILES, ids=[p.stem for p in OLD_FILES])
def test_a_plan_file_of_release_0_1_0_loads_as_the_typed_report(path, tmp_path):
    assert len(OLD_FILES) == 3
    with np.load(path, allow_pickle=False) as z:
        flat, q = json.loads(str(z["report"])), z["q"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        plan = Plan.load(path)
        r = plan.report
        assert r.to_dict() == flat  # key for key, value for value
        assert plan.success is r.success is flat["success"] is True and plan.failures == []
        assert np.array_equal(plan.q, q) and r.collision_free == flat["collision_free"]
        assert r.arm.min_distance_m == flat["arm_min_distance_m"] and r.goal.target == flat["goal"]
        assert r.goal.configuration == tuple(flat["goal_configuration"]) and r.planner.space == flat["space"]
        assert [s.to_dict() for s in r.stages] == flat["stages"] and r.extra == {}
        if flat["search"] is not None:
            assert isinstance(r.search, SearchReport) and r.search.stage == flat["search"]["stage"] == r.result_stage
            assert r.search.stages[0].candidates == tuple(flat["search"]["stages"][0]["candidates"])
        # saved again, the file holds the same report (the format did not change)
        with np.load(Plan.load(plan.save(tmp_path / "again.npz")).save(tmp_path / "b.npz"), allow_pickle=False) as z:
            assert json.loads(str(z["report"])) == flat


def test_a_plan_built_with_a_flat_report_converts_it():
    """A Plan constructed with a dict report (earlier code, tests) gets the typed report; unknown keys are kept."""
    N = 3
    plan = Plan(
        t=np.arange(N, dtype=float),
        q=np.zeros((N, 2)),
        ee=np.zeros((N, 3)),
        q_lfd=np.zeros((N, 2)),
        ee_lfd=np.zeros((N, 3)),
        fitness=np.zeros(1),
        obstacles=[],
        query=np.zeros(3),
        collision_free=True,
        report={"space": "joint", "arm_collision_free": False, "arm_min_distance_m": -0.002, "note": "x"},
    )
    assert isinstance(plan.report, PlanReport) and plan.report.arm.min_distance_m == -0.002
    assert plan.report.extra == {"note": "x"} and plan.report.ee is None and not plan.success
    assert plan.failures == ["whole arm in contact (min distance -2 mm)"]
    assert PlanReport.from_dict(plan.report.to_dict()) == plan.report
