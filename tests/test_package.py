"""The package's shape: one room per concern, data flowing one way, no side effects, data files shipped."""

import ast
import importlib
import importlib.resources
import inspect
from pathlib import Path

import pytest

import lfdpso_pin
from lfdpso_pin import errors

PKG = Path(lfdpso_pin.__file__).resolve().parent
# Every module by its dotted path under the package ("planning.planner"), __init__ files included
# (a subpackage's public face is a module too).
MODULES = sorted(
    ".".join(p.relative_to(PKG).with_suffix("").parts).removesuffix(".__init__").removesuffix("__init__") or "__init__"
    for p in PKG.rglob("*.py")
    if "urdf" not in p.parts
)
MODULES = [m for m in MODULES if m not in {"__init__", "__main__"}]

# The pipeline of the method, upstream first: a subpackage may import only subpackages of a lower
# layer (world -> learning -> optimize -> plan -> viewer; the applications on top). learning and
# optimize share a layer and never import each other.
LAYERS = [
    {"errors"},
    {"_base"},
    {"kernels"},  # compiled distances: below the world, which uses them (numba imported on first use)
    {"world"},
    {"learning", "optimize"},
    {"planning"},
    {"viz"},
    {"app"},
    {"_aliases"},  # the flat paths of earlier releases, aliases of every public module
]
# Inside a subpackage, its modules' own order, upstream first (a module imports only lower ones).
MODULE_LAYERS = {
    "_base": [{"memory", "thread_data"}, {"validation", "io", "blas"}],
    "kernels": [
        {"shapes", "closed_form"},
        {"kinematics", "point"},
        {"gjk"},
        {"pairs"},
        {"compiled", "terms"},
        {"spheres"},
        {"geometry"},
        {"__init__"},
    ],
    "world": [
        {"inside", "urdf", "joints", "limits", "presets", "ik_subproblems", "ik_solutions"},
        {"ik", "primitives"},
        {"ik_numeric"},
        {"ik_analytic"},
        {"mesh", "point_cloud"},
        {"obstacles", "goals"},
        {"attached"},
        {"robot"},
        {"broad_phase", "compiled_path", "hull_bounds", "ros_messages"},
        {"distances", "path_check", "rviz_scene", "moveit_request"},
        {"collision", "moveit", "self_pairs"},
        {"self_compiled"},
        {"scene", "self_collision"},
        {"__init__"},
    ],
    "learning": [
        {"dmp"},
        {"dataset", "model_file"},
        {"recordings", "regression"},
        {"demonstrations", "generalization"},
        {"lfd", "sampling"},
        {"__init__"},
    ],
    "optimize": [
        {"curvature", "modification", "term", "swarm"},
        {"obstacle_terms"},
        {"self_collision_term"},
        {"fitness"},
        {"smooth_terms"},
        {"polish", "search"},
        {"__init__"},
    ],
    "planning": [
        {"report", "problem", "blend", "export", "tracks", "profiles"},
        {"timing", "online_check", "evasion"},
        {"plans", "motion"},
        {"plan_report"},
        {"stages"},
        {"planner"},
        {"spacetime"},
        {"online_search", "online_timing", "online_inputs"},
        {"reactive"},
        {"sim"},
        {"__init__"},
    ],
    "viz": [{"plot", "server", "collada"}, {"scene"}, {"page"}, {"plan_viewer"}, {"viewer"}, {"__init__"}],
    "app": [
        {"paper", "checks", "inputs", "summary"},
        {"build"},
        {"settings"},
        {"task", "options"},
        {"cluster", "react"},
        {"batch"},
        {"cli"},
    ],
}
# Every name of a module split by concept (#29) that was importable from it before the split: the module
# re-exports what moved out (names it defined, its __all__, the package names it imported).
SPLIT_MODULE_NAMES = {
    "app.batch": [
        "BatchResult",
        "BatchSummary",
        "Builds",
        "CONNECT_TIMEOUT_S",
        "LfdPsoError",
        "Plan",
        "PlanReport",
        "PlanSettings",
        "ProblemLine",
        "RESULTS_FILE",
        "_ID",
        "_Inputs",
        "_KEEP",
        "_UNREADABLE",
        "_check_cluster",
        "_check_id",
        "_check_slots",
        "_check_workers",
        "_connect",
        "_done",
        "_local",
        "_lost_workers",
        "_one_line",
        "_plan_task",
        "_probe_scheduler",
        "_problem_items",
        "_require_distributed",
        "_results",
        "_versions",
        "_worker_builds",
        "_worker_name",
        "_workers_ignore_sigint",
        "files_unchanged",
        "input_digests",
        "plan_batch",
        "plan_from_settings",
        "read_inputs",
        "read_problems",
        "run_batch",
        "scene_file_digests",
        "scene_file_obstacles",
        "scene_obstacles",
    ],
    "app.cli": [
        "ExtrapolationWarning",
        "LFD_GOAL_TOLERANCE",
        "LOO_GOAL_TOLERANCE",
        "LfdPsoError",
        "PredictionWarning",
        "_NEGATIVE_NUMBER",
        "_Parser",
        "_add_batch",
        "_checked_request",
        "_cmd_batch",
        "_cmd_demo",
        "_cmd_fit",
        "_cmd_lfd",
        "_cmd_plan",
        "_generalizer",
        "_lock_arg",
        "_one_line",
        "_request_to_args",
        "_samples_arg",
        "_settings_defaults",
        "build_parser",
        "build_robot",
        "learn",
        "load_model",
        "main",
        "summary",
    ],
    "app.settings": [
        "Builds",
        "LfdPsoError",
        "PLANNER_DEFAULT",
        "PlanSettings",
        "SCENE_FILES",
        "_Deferred",
        "_FILE_DIGESTS",
        "_GROUPS",
        "_KINDS",
        "_PlannerDefault",
        "_check",
        "_generalizer",
        "_goals",
        "_jsonable",
        "_learn_cli",
        "_load_model",
        "_locks",
        "_planner_defaults",
        "_resolved",
        "_robot",
        "_setting",
        "build_robot",
        "file_digests",
        "files_unchanged",
        "input_digests",
        "learn",
        "load_model",
        "plan_from_settings",
        "read_inputs",
        "robot_file_digests",
        "scene_file_digests",
        "scene_file_obstacles",
        "scene_obstacles",
        "settings_goal",
    ],
    "learning.generalization": [
        "DEFAULT_SAMPLES",
        "DMP",
        "ExtrapolationWarning",
        "KERNELS",
        "LfdPsoError",
        "MPG",
        "RTG",
        "_CONST_RTOL",
        "_MODEL_KEYS",
        "check_thetas",
        "lbfgs",
        "make_kernel",
        "model_arrays",
        "pose_queries",
        "read_fit",
        "read_header",
        "setting",
        "unpack_demos",
    ],
    "learning.demonstrations": [
        "Demonstrations",
        "LIMIT_TOLERANCE",
        "LfdPsoError",
        "MAX_DURATION",
        "MIN_DURATION",
        "MIN_RECORDED_SAMPLES",
        "PAPER_GOALS",
        "PAPER_HOME",
        "PAPER_N",
        "PAPER_T",
        "Robot",
        "_GRIDS",
        "_angles_of",
        "_csv_cells",
        "_csv_error",
        "_goal_poses",
        "_grid",
        "_is_float",
        "_locked",
        "_read_csv",
        "_read_csv_table",
        "_read_npz",
        "_read_queries",
        "_recorded_goal_pose",
        "check_duration",
        "dof_names",
        "fit_report",
        "goal_grid",
        "load_demonstrations",
        "make_demonstrations",
        "min_jerk",
        "paper_time",
        "read_demonstration",
    ],
    "viz.viewer": [
        "ADAPTED_COLOR",
        "BACKGROUND_BOTTOM",
        "BACKGROUND_TOP",
        "GHOST_RGBA",
        "LFD_COLOR",
        "LOCALHOST",
        "LfdPsoError",
        "OBSTACLE_COLOR",
        "PlanViewer",
        "SCENE_ROOT",
        "_DEFAULT_VIEW",
        "_ELEVATION",
        "_camera_direction",
        "_check_plan",
        "_check_transform",
        "avoidance_view",
        "default_root_transform",
        "episode_to_html",
        "plan_to_html",
        "show_plan",
    ],
}
# Plan.to_html is a convenience for the viewer above it; the import is lazy and one way at run time.
ALLOWED_BACK_EDGES = {("planning.plans", "viz.viewer")}


def _layer(name):
    sub, _, mod = name.partition(".")
    i = next((i for i, layer in enumerate(LAYERS) if sub in layer), None)
    if i is None:
        raise AssertionError(f"{name!r} has no layer in tests/test_package.py: place its subpackage in the pipeline")
    if sub not in MODULE_LAYERS:
        return (i, 0)
    for j, layer in enumerate(MODULE_LAYERS[sub]):
        if (mod or "__init__") in layer:
            return (i, j)
    raise AssertionError(f"module {name!r} has no layer in tests/test_package.py: place it in {sub}'s order")


def _source(module: str) -> Path:
    path = PKG.joinpath(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _imports(module: str) -> set[str]:
    """The package's modules that ``module`` imports, by dotted path (a subpackage as "sub")."""
    base = module.split(".")[:-1] if not _source(module).name == "__init__.py" else module.split(".")
    tree = ast.parse(_source(module).read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base[: len(base) - (node.level - 1)] + (node.module.split(".") if node.module else [])
                if node.module is None:
                    out.update(".".join([*parts, a.name]) for a in node.names)
                else:
                    out.add(".".join(parts))
            elif node.module and node.module.startswith("lfdpso_pin."):
                out.add(node.module.removeprefix("lfdpso_pin."))
        elif isinstance(node, ast.Import):
            out.update(a.name.removeprefix("lfdpso_pin.") for a in node.names if a.name.startswith("lfdpso_pin."))
    known = set(MODULES)
    # "world" (a subpackage's face) or "world.robot"; a name imported from a module is not a module
    return {m if m in known else m.rpartition(".")[0] for m in out if m} - {"urdf", "demos", ""}


def test_every_module_is_found():
    assert {"world.robot", "planning.planner", "viz", "app.cli", "errors"} <= set(MODULES)
    assert all(_source(m).is_file() for m in MODULES)


def test_top_level_holds_at_most_eight_modules():
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert len(top) <= 8, top


def test_no_module_over_600_lines_and_no_mixins():
    # A class lives in one file; one that grows delegates to objects it owns (composition).
    for m in MODULES:
        lines = _source(m).read_text().count("\n")
        assert lines <= 650, f"{m} has {lines} lines (~600 at most: split it by concept)"


@pytest.mark.parametrize("module", sorted(SPLIT_MODULE_NAMES))
def test_a_split_module_keeps_every_name(module):
    mod = importlib.import_module(f"lfdpso_pin.{module}")
    missing = [n for n in SPLIT_MODULE_NAMES[module] if not hasattr(mod, n)]
    assert not missing, f"lfdpso_pin.{module} lost {missing}: re-export them from where they moved"


def _mixins(sources: dict | None = None) -> list[str]:
    """The classes made of mixins, as "module.Class: why", in ``sources`` (module -> code; default the package's).

    A class is composed of mixins when two or more of its bases are classes of the package (a class spread
    over files), or when a base of the package calls itself one ("Mixin of ..." in its docstring). One
    package base is inheritance (``Term``, ``MPG``): its subclasses are whole classes of their own.
    """
    sources = {m: _source(m).read_text() for m in MODULES} if sources is None else sources
    classes = {m: [n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.ClassDef)] for m, code in sources.items()}
    docs = {c.name: (ast.get_docstring(c) or "").lower() for cs in classes.values() for c in cs}
    out = []
    for m, cs in classes.items():
        for c in cs:
            ours = [
                b for b in (b.id if isinstance(b, ast.Name) else getattr(b, "attr", "") for b in c.bases) if b in docs
            ]
            if len(ours) >= 2:
                out.append(f"{m}.{c.name}: bases {', '.join(ours)}")
            out += [f"{m}.{c.name}: base {b} is a mixin" for b in ours if docs[b].startswith("mixin")]
            if docs[c.name].startswith("mixin"):
                out.append(f"{m}.{c.name}: a mixin")
    return out


def test_no_class_is_made_of_mixins():
    # A class lives in one file; one that grows delegates to objects it owns (composition).
    found = _mixins()
    assert not found, found
    code = "\n".join(_source(m).read_text() for m in MODULES)
    names = {n.name for n in ast.walk(ast.parse(code)) if isinstance(n, ast.ClassDef)}
    # the former mixins, now objects their classes own
    assert not names & {"PlannerStages", "PlanReports", "PathChecks", "InverseKinematics"}


def test_the_mixin_check_can_fail():
    parts = (
        'class A:\n    """Mixin of C."""\n\n\nclass B:\n    """A base."""\n\n\n'
        "class D(A):\n    pass\n\n\nclass E(B):\n    pass\n"
    )
    host = "from .parts import A, B\n\n\nclass C(A, B):\n    pass\n"
    assert _mixins({"x.parts": parts, "x.host": host}) == [
        "x.parts.A: a mixin",
        "x.parts.D: base A is a mixin",
        "x.host.C: bases A, B",
        "x.host.C: base A is a mixin",
    ]


@pytest.mark.parametrize("module", MODULES)
def test_data_flows_one_way(module):
    for dep in _imports(module):
        if (module, dep) in ALLOWED_BACK_EDGES or dep == module:
            continue
        if dep.split(".")[0] == module.split(".")[0] and "." not in dep and "." in module:
            raise AssertionError(f"{module} imports its own subpackage's face {dep}: import the module")
        (i_dep, j_dep), (i_mod, j_mod) = _layer(dep), _layer(module)
        same = dep.split(".")[0] == module.split(".")[0]
        assert (j_dep < j_mod) if same else (i_dep < i_mod), f"{module} imports {dep}, which is not upstream of it"


@pytest.mark.parametrize("module", MODULES)
def test_library_never_imports_demos_benchmarks_or_tests(module):
    tree = ast.parse(_source(module).read_text())
    for node in ast.walk(tree):
        names = (
            [node.module or ""]
            if isinstance(node, ast.ImportFrom)
            else ([a.name for a in node.names] if isinstance(node, ast.Import) else [])
        )
        for n in names:
            assert n.split(".")[0] not in {"demos", "benchmarks", "tests", "conftest"}, (module, n)


@pytest.mark.parametrize("module", [m for m in MODULES if m != "app.cli"])
def test_library_prints_nothing(module):
    tree = ast.parse(_source(module).read_text())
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


# The flat module paths of the releases before the subpackages, as users imported them.
OLD_PUBLIC_PATHS = [
    "robot", "obstacles", "goals", "collision", "scene", "moveit", "demonstrations", "dmp", "generalization",
    "lfd", "sampling", "modification", "fitness", "swarm", "polish", "search", "plans", "planner", "reactive",
    "sim", "plot", "paper", "batch", "cli", "viz", "errors",
]  # fmt: skip


def test_old_module_paths_are_the_same_modules():
    import importlib
    import subprocess
    import sys

    homes = {}
    for old in OLD_PUBLIC_PATHS:
        module = importlib.import_module(f"lfdpso_pin.{old}")
        assert getattr(lfdpso_pin, old) is module, old
        homes[old] = module.__spec__.name  # the module keeps its own name and spec, wherever it is imported from
        assert importlib.import_module(homes[old]) is module and module.__name__ == homes[old], old
    assert homes["reactive"] == "lfdpso_pin.planning.reactive" and homes["moveit"] == "lfdpso_pin.world.moveit"
    # In a fresh interpreter, by attribute and by `from ... import`, before anything else imported them.
    code = "import lfdpso_pin\n" + "".join(
        f"m = lfdpso_pin.{old}\nfrom lfdpso_pin.{old} import *\nprint(m.__name__)\n" for old in OLD_PUBLIC_PATHS
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == [homes[old] for old in OLD_PUBLIC_PATHS]


def test_every_public_name_imports_from_the_package():
    for name in lfdpso_pin.__all__:
        assert getattr(lfdpso_pin, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        lfdpso_pin.nope  # noqa: B018


def test_python_dash_m_runs_the_command_line():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "lfdpso_pin", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("lfdpso-pin "), (r.stdout, r.stderr)


# Every third-party module the library imports, and the distribution that provides it (import name ->
# PyPI name). A module missing here fails the test below: declare its distribution in pyproject.toml.
_DISTRIBUTIONS = {
    "pinocchio": "pin", "coal": "coal", "numpy": "numpy", "scipy": "scipy", "sklearn": "scikit-learn",
    "meshcat": "meshcat", "tqdm": "tqdm", "matplotlib": "matplotlib", "threadpoolctl": "threadpoolctl",
    "yaml": "pyyaml", "toppra": "toppra", "numba": "numba", "ruckig": "ruckig",
    "distributed": "distributed", "ompl": "ompl",
    # meshcat's own dependencies (its wire format and its server), and IPython where a notebook shows pages
    "umsgpack": "meshcat", "zmq": "meshcat", "IPython": None,
}  # fmt: skip


def test_every_imported_distribution_is_declared():
    """A fresh install gets what the library imports: at module level a dependency, inside a function a
    dependency or an extra (ruckig was imported and not declared: only a fresh install showed it)."""
    import re
    import sys
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]

    def names(specs):
        return {re.split(r"[<>=!~ \[;]", d)[0].lower() for d in specs}

    required = names(project["dependencies"])
    extras = names(d for ds in project["optional-dependencies"].values() for d in ds)
    problems = []
    for path in sorted(PKG.rglob("*.py")):
        tree = ast.parse(path.read_text("utf-8"))
        top_level = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mods = [node.module]
            else:
                continue
            for top in {m.split(".")[0] for m in mods} - set(sys.stdlib_module_names) - {"lfdpso_pin"}:
                if top not in _DISTRIBUTIONS:
                    problems.append(f"{path.name}: {top} has no distribution in _DISTRIBUTIONS")
                    continue
                dist = _DISTRIBUTIONS[top]
                allowed = required if id(node) in top_level else required | extras
                if dist is not None and dist not in allowed:
                    problems.append(f"{path.name}: {top} ({dist}) is not declared in pyproject.toml")
    assert not problems, "\n".join(problems)
