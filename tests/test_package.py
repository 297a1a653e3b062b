"""The package's shape: one room per concern, data flowing one way, no side effects, data files shipped."""

import ast
import importlib.resources
import inspect
from pathlib import Path

import pytest

import lfdpso_pin
from lfdpso_pin import errors

PKG = Path(lfdpso_pin.__file__).resolve().parent
MODULES = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")

# The pipeline of the method, upstream first: a module may import only modules of a lower layer
# (demos -> DMP -> generalization -> LfD trajectory -> optimizer -> plan -> viewer). The viewer and
# the figures read plans; the CLI and the batch runner sit on top of everything.
LAYERS = [
    {"errors"},
    {"_memory"},  # _io bounds what it reads by the memory available
    {"_validation", "_io", "_blas", "_inside", "_curvature"},
    {"_ik"},  # the robot's inverse kinematics (split from robot)
    {"robot", "obstacles", "goals"},
    {"modification", "_term"},  # the parameterizations X -> P_mod; the terms' base class (split from fitness)
    {"_obstacle_terms"},  # the obstacle terms, eq. (13) (split from fitness)
    {"_broad_phase"},  # collision.py split by concern: the batched yes/no tests and the scene's GeometryData helpers
    {"_path_check"},  # ... the path checks (reach, swept bounds, sub-steps)
    {"demonstrations", "dmp", "collision", "fitness", "swarm", "moveit"},
    {"_dataset", "_model_file"},  # generalization's data set Z and GPR prior; its model file (#23: split)
    {"generalization", "polish", "scene", "lfd", "search", "sampling"},  # sampling: the waypoint count (#23)
    {"plans"},  # a plan and its file: what the planner returns
    {"_plan_report", "_stages"},  # the planner's verdicts and reports; its polish stage and global search (split)
    {"planner", "paper"},
    {"_spacetime"},  # checks against moving spheres (reactive's)
    {"reactive"},  # online re-planning (#24): builds on the planner's settings
    {"sim"},  # the simulated clock for online controllers
    {"plot"},
    {"_viz_server"},  # the meshcat-server subprocess
    {"_viz_scene"},  # what the viewer draws: colours, obstacles, ghost
    {"_viz_page"},  # the static page: compact commands, legend
    {"viz"},
    {"_settings"},  # batch (#12): settings -> robot, generalizer, planner -> plan, for plan and batch alike
    {"batch"},
    {"cli"},
]
# Plan.to_html is a convenience for the viewer below it; the import is lazy and one way at run time.
ALLOWED_BACK_EDGES = {("plans", "viz")}


def _layer(name):
    for i, layer in enumerate(LAYERS):
        if name in layer:
            return i
    raise AssertionError(f"module {name!r} has no layer in tests/test_package.py: place it in the pipeline")


def _imports(module: str) -> set[str]:
    tree = ast.parse((PKG / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                out.add(node.module.split(".")[0])
            elif node.level == 1:
                out.update(a.name for a in node.names)
            elif node.module and node.module.startswith("lfdpso_pin."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("lfdpso_pin."))
    return out - {"urdf", "demos"}


@pytest.mark.parametrize("module", MODULES)
def test_data_flows_one_way(module):
    for dep in _imports(module):
        if (module, dep) in ALLOWED_BACK_EDGES:
            continue
        assert _layer(dep) < _layer(module), f"{module} imports {dep}, which is not upstream of it"


@pytest.mark.parametrize("module", MODULES)
def test_library_never_imports_demos_benchmarks_or_tests(module):
    tree = ast.parse((PKG / f"{module}.py").read_text())
    for node in ast.walk(tree):
        names = (
            [node.module or ""]
            if isinstance(node, ast.ImportFrom)
            else ([a.name for a in node.names] if isinstance(node, ast.Import) else [])
        )
        for n in names:
            assert n.split(".")[0] not in {"demos", "benchmarks", "tests", "conftest"}, (module, n)


@pytest.mark.parametrize("module", [m for m in MODULES if m != "cli"])
def test_library_prints_nothing(module):
    tree = ast.parse((PKG / f"{module}.py").read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"]
    assert not calls, f"{module} calls print() at line {calls[0].lineno}"


def test_errors_module_holds_exception_classes_only():
    public = {k: v for k, v in vars(errors).items() if not k.startswith("_") and k != "annotations"}
    assert public, "no exception classes"
    for name, obj in public.items():
        assert inspect.isclass(obj) and issubclass(obj, (Exception, Warning)), name


def test_paper_arm_urdf_is_package_data():
    urdf = importlib.resources.files("lfdpso_pin.urdf") / "paper_arm.urdf"
    assert urdf.is_file() and "<robot" in urdf.read_text()
    assert (importlib.resources.files("lfdpso_pin.demos") / "paper.py").is_file()
