"""Persistence: MPG/RTG and Plan round trips through .npz without pickle, and refused files.

A saved generalizer must predict bit-identically after loading (np.array_equal, not allclose);
a saved plan must come back field by field, its JSON report included. Files that hold pickled
objects, or are not archives of this library, are refused with an LfdPsoError naming the problem.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin.errors import ExtrapolationWarning, LfdPsoError
from lfdpso_pin.generalization import MPG, RTG
from lfdpso_pin.planner import LfdPsoPlanner, Plan

QUERY = np.array([0.12, -0.04, 0.04])
OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
PLAN_ARRAYS = ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query")  # in the file
# On the Plan: the same arrays, with the spheres as rows (Plan.obstacles holds typed objects).
ARRAY_FIELDS = ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "spheres", "query")
# Held-out queries: inside the box, on its corner, and outside it (extrapolation must match too).
QUERIES = np.array([[0.13, 0.01, -0.03], [0.155, -0.035, 0.025], [0.16, 0.04, -0.04], [0.17, 0.05, 0.0]])


@pytest.fixture(scope="module")
def models(demos):
    return {
        "MPG": MPG().fit(demos.queries, demos),
        "RTG": RTG(bandwidth=0.3).fit(demos.queries, demos),
        "MPG-matern": MPG(kernel="matern", n_basis=12).fit(demos.queries, demos),
    }


@pytest.fixture(scope="module")
def plan(robot, models):
    planner = LfdPsoPlanner(robot, models["MPG"], OBSTACLES, particles=8, iterations=4, polish=False)
    return planner.plan(QUERY, seed=1)


# ----------------------------------------------------------------------------- generalizers
def _predictions(model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        single = [model.predict(q) for q in QUERIES]
        params = [model.predict_params(q) for q in QUERIES]
        batch = model.predict_batch(QUERIES)
        other_start = model.predict(QUERIES[0], y0=model.predict(QUERIES[1])[1][0] + 0.01)
    return single, params, batch, other_start


@pytest.mark.parametrize("name", ["MPG", "RTG", "MPG-matern"])
def test_generalizer_round_trip_predicts_identically(models, tmp_path, name):
    model = models[name]
    written = model.save(tmp_path / "model.npz")
    assert written == tmp_path / "model.npz"
    loaded = type(model).load(written)
    assert type(loaded) is type(model) and loaded.get_params() == model.get_params()
    a, b = _predictions(model), _predictions(loaded)
    for (ta, qa), (tb, qb) in zip(a[0], b[0]):
        assert np.array_equal(ta, tb) and np.array_equal(qa, qb)
    for pa, pb in zip(a[1], b[1]):
        assert pa.keys() == pb.keys() and all(np.array_equal(pa[k], pb[k]) for k in pa)
    for x, y in zip(a[2] + a[3], b[2] + b[3]):
        assert np.array_equal(x, y)
    # A second round trip changes nothing either (the loaded model is saved the same way).
    again = type(model).load(loaded.save(tmp_path / "again.npz"))
    for x, y in zip(_predictions(again)[2], a[2]):
        assert np.array_equal(x, y)


def test_generalizer_file_holds_no_pickle(models, tmp_path):
    path = models["RTG"].save(tmp_path / "model.npz")
    with np.load(path, allow_pickle=False) as f:  # raises if any member were an object array
        dtypes = {k: f[k].dtype.kind for k in f.files}
    assert "O" not in dtypes.values()
    assert {"X_train", "Y_train", "theta", "t", "bandwidth"} <= dtypes.keys()


def test_generalizer_save_without_suffix(models, tmp_path):
    # numpy appends .npz to a bare name; save reports the real file and load accepts either name.
    written = models["MPG"].save(tmp_path / "model")
    assert written == tmp_path / "model.npz" and written.is_file()
    for path in (tmp_path / "model", written):
        assert np.array_equal(MPG.load(path).predict(QUERIES[0])[1], models["MPG"].predict(QUERIES[0])[1])


def test_load_checks_the_model_class(models, tmp_path):
    models["MPG"].save(tmp_path / "mpg.npz")
    with pytest.raises(LfdPsoError, match="holds a MPG model, not a RTG"):
        RTG.load(tmp_path / "mpg.npz")
    models["RTG"].save(tmp_path / "rtg.npz")
    assert type(MPG.load(tmp_path / "rtg.npz")) is RTG  # the base class dispatches


# -------------------------------------------------------------------------------------- plans
def test_plan_round_trip_every_field(plan, robot, tmp_path):
    path = plan.save(tmp_path / "sub" / "plan.npz")  # parent folders are created
    assert path.is_file()
    loaded = Plan.load(path, robot=robot)
    for k in ARRAY_FIELDS:
        a, b = getattr(plan, k), getattr(loaded, k)
        assert b.dtype == np.float64 and np.array_equal(np.asarray(a, dtype=float), b), k
    assert loaded.obstacles == plan.obstacles  # typed, rebuilt from the report's scene entries
    assert loaded.collision_free is plan.collision_free
    # The report goes through JSON: the same typed report, and the same flat object (floats exactly,
    # nested dicts too).
    assert loaded.report == plan.report
    assert loaded.report.to_dict() == json.loads(json.dumps(plan.report.to_dict()))
    assert loaded.report.fitness == plan.report.fitness and loaded.report.timing == plan.report.timing
    assert loaded.report.goal.error_m == plan.report.goal.error_m
    assert loaded.report.fitness.terms_final == plan.report.fitness.terms_final
    assert loaded.robot is robot
    assert Plan.load(path).robot is None
    # Saving the loaded plan again writes the same content.
    again = Plan.load(loaded.save(tmp_path / "again.npz"))
    assert all(np.array_equal(getattr(again, k), getattr(loaded, k)) for k in ARRAY_FIELDS)
    assert again.obstacles == loaded.obstacles
    assert again.report == loaded.report


def test_plan_file_holds_no_pickle(plan, tmp_path):
    path = plan.save(tmp_path / "plan.npz")
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype.kind != "O" for k in z.files)
        assert json.loads(str(z["report"])) == json.loads(json.dumps(plan.report.to_dict()))


def test_plan_arrays_are_what_was_planned(plan, robot, tmp_path):
    # Independent of the file: the arrays the plan carries are consistent with each other.
    loaded = Plan.load(plan.save(tmp_path / "plan.npz"))
    np.testing.assert_allclose(robot.fk_batch(loaded.q), loaded.ee, atol=1e-12)
    assert np.array_equal(loaded.spheres, OBSTACLES) and np.array_equal(loaded.query, QUERY)
    assert loaded.fitness.shape == (5,) and loaded.fitness[-1] == loaded.report.fitness.final


# ---------------------------------------------------------------------------- refused files
def _plan_arrays(plan):
    return {k: np.asarray(plan.spheres if k == "obstacles" else getattr(plan, k), dtype=float) for k in PLAN_ARRAYS}


def test_plan_with_object_array_is_refused(plan, tmp_path):
    # np.savez's allow_pickle default writes object arrays (pickled): a complete plan file whose
    # report is a dict object, and one whose q is an object array.
    path = tmp_path / "pickled_report.npz"
    np.savez(path, **_plan_arrays(plan), collision_free=np.array(False), report=np.array([plan.report], dtype=object))
    with pytest.raises(LfdPsoError, match="refusing to load .*[Oo]bject arrays"):
        Plan.load(path)
    path = tmp_path / "pickled_q.npz"
    np.savez(path, **{**_plan_arrays(plan), "q": np.array([None, 1.0], dtype=object)}, collision_free=np.array(False))
    with pytest.raises(LfdPsoError, match="refusing to load"):
        Plan.load(path)


def test_model_with_object_array_is_refused(models, tmp_path):
    path = models["MPG"].save(tmp_path / "model.npz")
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    data["theta"] = np.array([data["theta"]], dtype=object)
    np.savez(tmp_path / "pickled.npz", **data)
    with pytest.raises(LfdPsoError, match="refusing to load .*object arrays, which would need pickle"):
        MPG.load(tmp_path / "pickled.npz")


@pytest.mark.parametrize("loader", ["MPG", "Plan"])
def test_pickled_npy_is_refused(tmp_path, loader):
    path = tmp_path / "obj.npy"
    np.save(path, np.array([{"a": 1}], dtype=object))  # a pickle inside a .npy
    load = MPG.load if loader == "MPG" else Plan.load
    with pytest.raises(LfdPsoError, match="refusing to load"):
        load(path)


@pytest.mark.parametrize("loader", ["MPG", "Plan"])
def test_missing_file_is_refused(tmp_path, loader):
    load = MPG.load if loader == "MPG" else Plan.load
    with pytest.raises(LfdPsoError, match="not found|no such"):
        load(tmp_path / "missing.npz")


def test_foreign_npz_is_refused(tmp_path):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(LfdPsoError, match="not written by MPG.save"):
        MPG.load(tmp_path / "other.npz")
    with pytest.raises(LfdPsoError, match="not a plan file: missing t, q"):
        Plan.load(tmp_path / "other.npz")


@pytest.mark.parametrize("content", ["empty", "text", "bad-zip", "npy"])
def test_damaged_model_file_is_refused(tmp_path, content):
    path = tmp_path / "model.npz"
    if content == "empty":
        path.write_bytes(b"")
    elif content == "text":
        path.write_text("not a model")
    elif content == "bad-zip":
        path.write_bytes(b"PK\x03\x04" + b"\x00" * 64)
    else:
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))  # a plain .npy under an .npz name
    with pytest.raises(LfdPsoError, match="not a .npz model file|refusing to load"):
        MPG.load(path)


def test_truncated_model_file_is_refused(models, tmp_path):
    path = models["MPG"].save(tmp_path / "model.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LfdPsoError, match="model file|damaged"):
        MPG.load(path)


def test_edited_model_file_is_refused(models, tmp_path):
    path = models["MPG"].save(tmp_path / "model.npz")
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    bad = dict(data, Y_train=data["Y_train"][:, :-1])
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(LfdPsoError, match="Y_train must have shape"):
        MPG.load(tmp_path / "bad.npz")
    bad = dict(data, X_train=np.where(np.arange(3) == 1, np.nan, data["X_train"]))
    np.savez(tmp_path / "nan.npz", **bad)
    with pytest.raises(LfdPsoError, match="X_train contains NaN"):
        MPG.load(tmp_path / "nan.npz")
    bad = dict(data, n_joints=np.array([3, 3]))
    np.savez(tmp_path / "shape.npz", **bad)
    with pytest.raises(LfdPsoError, match="damaged"):
        MPG.load(tmp_path / "shape.npz")


@pytest.mark.parametrize("content", ["empty", "bad-zip", "npy"])
def test_damaged_plan_file_is_refused(tmp_path, content):
    path = tmp_path / "plan.npz"
    if content == "empty":
        path.write_bytes(b"")
    elif content == "bad-zip":
        path.write_bytes(b"PK\x03\x04" + b"\x00" * 64)
    else:
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))
    with pytest.raises(LfdPsoError):
        Plan.load(path)


def test_plan_save_without_suffix(plan, tmp_path):
    written = plan.save(tmp_path / "plan")
    assert written.is_file()
    assert np.array_equal(Plan.load(tmp_path / "plan").q, plan.q)


def test_plan_report_with_every_obstacle_type_round_trips(arm, mpg, tmp_path):
    from lfdpso_pin.collision import Box, Capsule, Cylinder, Sphere
    from lfdpso_pin.planner import LfdPsoPlanner

    obstacles = [
        Sphere((0.15, -0.01, -0.05), 0.04),
        Box((0.10, -0.02, -0.14), (0.01, 0.01, 0.01)),
        Capsule((0.13, 0.06, 0.0), (0.13, 0.08, 0.0), 0.005),
        Cylinder((0.13, -0.08, 0.0), 0.005, 0.02, pin.rpy.rpyToMatrix(0.3, 0.2, 0.1), name="can"),
    ]
    plan = LfdPsoPlanner(arm, mpg, obstacles, space="joint", particles=4, iterations=2).plan([0.12, -0.04, 0.04])
    loaded = Plan.load(plan.save(tmp_path / "p.npz"))
    assert loaded.report == plan.report
    assert [o["type"] for o in loaded.report.obstacles] == ["Sphere", "Box", "Capsule", "Cylinder"]
    assert loaded.obstacles == obstacles and loaded.obstacles[3].name == "can"


def test_plan_obstacles_are_typed_and_round_trip(robot, mpg, tmp_path):
    from lfdpso_pin.collision import Box, Sphere

    box = Box([0.10, -0.02, -0.14], [0.01, 0.02, 0.03], name="tray")
    sphere = Sphere([0.15, -0.01, -0.05], 0.04)
    p = LfdPsoPlanner(robot, mpg, [sphere, box], space="joint").plan(QUERY, seed=0)
    assert p.obstacles == [sphere, box]
    np.testing.assert_array_equal(p.spheres, [[0.15, -0.01, -0.05, 0.04]])
    path = p.save(tmp_path / "p.npz")
    with np.load(path, allow_pickle=False) as z:  # the (O, 4) sphere array of earlier versions is kept
        np.testing.assert_array_equal(z["obstacles"], p.spheres)
    loaded = Plan.load(path)
    assert loaded.obstacles == [sphere, box] and isinstance(loaded.obstacles[1], Box)
    assert "2 obstacle(s)" in repr(loaded)


def test_plan_from_a_file_without_scene_entries_has_its_spheres(plan, tmp_path):
    path = plan.save(tmp_path / "p.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    report = json.loads(str(arrays["report"]))
    report.pop("obstacles")
    arrays["report"] = np.array(json.dumps(report))
    np.savez(tmp_path / "old.npz", **arrays)
    loaded = Plan.load(tmp_path / "old.npz")
    np.testing.assert_array_equal(loaded.spheres, plan.spheres)
    assert all(type(o).__name__ == "Sphere" for o in loaded.obstacles)
