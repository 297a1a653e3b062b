"""The README and docs/*.md say what the code does.

* Their code blocks marked ``<!-- readme-test: NAME -->`` (Python or sh) run as written, in a fresh folder.
* Every ``lfdpso_pin.…`` path they write imports, every call to the library they write binds to its real
  signature (and the API table's literal defaults are the real ones), every ``lfdpso-pin`` option they
  name exists, and docs/layout.md names every module of the package.
* Their generated tables (the paper's experiment) are the output of a fresh run of the committed code.
"""

import ast
import importlib
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import lfdpso_pin

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
TEXT = {doc: doc.read_text(encoding="utf-8") for doc in DOCS}
BLOCK = re.compile(r"<!-- readme-test: ([\w-]+) -->\n```(python|sh)\n(.*?)```", re.S)
FOUND = [(name, doc, lang, code) for doc in DOCS for name, lang, code in BLOCK.findall(TEXT[doc])]
BLOCKS = {name: (doc, lang, code) for name, doc, lang, code in FOUND}
# Every fenced code block (tested or not), with its language, and every inline code span, by document.
FENCED = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")


def _prose(text: str) -> str:
    return FENCED.sub("", text)


def test_the_docs_exist_and_the_readme_fits_a_screens_scroll():
    assert len(README.read_text().splitlines()) <= 300
    for page in ("api", "cli", "moveit", "hard-scenes", "online", "batch", "reliability", "benchmarks", "layout"):
        assert (ROOT / "docs" / f"{page}.md") in DOCS
    # Every page is in the README's map of the docs, and every link of the map leads to a page.
    links = set(re.findall(r"\]\((docs/[\w-]+\.md)\)", TEXT[README]))
    assert {f"docs/{d.name}" for d in DOCS[1:]} <= links
    assert all((ROOT / link).is_file() for link in links)


def test_the_pinocchio_section_is_tested():
    assert BLOCKS["pinocchio-project"][0] == README


def test_block_names_are_unique():
    names = [name for name, *_ in FOUND]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)


def _written(code: str) -> list[str]:
    """The files a block says it writes: ``.save("f")``, ``.to_html("f")``, ``--out f``, ``--html f``."""
    return [a or b for a, b in re.findall(r"\.(?:save|to_html)\(\"([^\"]+)\"\)|--(?:out|html) (\S+)", code)]


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_doc_block_runs(name, tmp_path):
    doc, lang, code = BLOCKS[name]
    script = tmp_path / f"{name}.{'py' if lang == 'python' else 'sh'}"
    script.write_text(code)
    # sh blocks call lfdpso-pin, which sits beside this interpreter.
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    cmd = [sys.executable, str(script)] if lang == "python" else ["bash", "-euo", "pipefail", str(script)]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, f"{doc.name}, block {name}:\n{r.stdout}\n{r.stderr}"
    for path in _written(code):
        assert (tmp_path / path).is_file(), f"{doc.name}, block {name} did not write {path}"


# ---------------------------------------------------------------- module paths and calls
def _resolve(dotted: str):
    """The object a dotted path under lfdpso_pin names: modules imported, then attributes; raises if none."""
    parts = dotted.split(".")
    obj, name = lfdpso_pin, "lfdpso_pin"
    for part in parts[1:]:
        name += "." + part
        if inspect.ismodule(obj):
            try:
                obj = importlib.import_module(name)
                continue
            except ModuleNotFoundError as exc:
                if exc.name != name:
                    raise
        obj = getattr(obj, part)
    return obj


MODULE_PATH = re.compile(r"\blfdpso_pin(?:\.\w+)+")
IMPORT = re.compile(r"^\s*from (lfdpso_pin[\w.]*) import (?:\(([^)]*)\)|([\w, ]+)$)", re.M)


def _mentioned_paths() -> dict[str, list[str]]:
    paths = {}
    for doc, text in TEXT.items():
        for path in MODULE_PATH.findall(text):
            paths.setdefault(path, []).append(doc.name)
        for module, wrapped, names in IMPORT.findall(text):
            for n in re.split(r"[\s,]+", (wrapped or names).strip()):
                if n:
                    paths.setdefault(f"{module}.{n}", []).append(doc.name)
    return paths


def test_every_module_path_in_the_docs_imports():
    paths = _mentioned_paths()
    assert len(paths) > 20  # the pattern finds them
    bad = []
    for path, where in sorted(paths.items()):
        try:
            _resolve(path)
        except (ImportError, AttributeError) as exc:
            bad.append(f"{path} ({', '.join(sorted(set(where)))}): {exc}")
    assert not bad, "\n".join(bad)


SUBPACKAGES = {"world", "learning", "optimize", "planning", "viz", "app"}
#: The names the docs give instances, by the class they are: `planner.with_obstacles(moved)` is
#: LfdPsoPlanner.with_obstacles.
VARIABLES = {
    "robot": "lfdpso_pin.Robot",
    "planner": "lfdpso_pin.LfdPsoPlanner",
    "plan": "lfdpso_pin.Plan",
    "mpg": "lfdpso_pin.MPG",
    "demos": "lfdpso_pin.Demonstrations",
    "rp": "lfdpso_pin.reactive.ReactivePlanner",
    "motion": "lfdpso_pin.reactive.Motion",
}


def _library_name(expr: ast.expr, names: dict[str, str] | None) -> str | None:
    """The dotted lfdpso_pin path of a call's function, if it is the library's; else None.

    In a code block (``names``: what it imported from lfdpso_pin) only imported names and ``lfdpso_pin.…``
    are the library's: ``planner.plan(...)`` calls a variable. In prose (``names`` None) a bare head is the
    library's when it is a public class or function of ``lfdpso_pin`` or one of its subpackages."""
    chain = []
    while isinstance(expr, ast.Attribute):
        chain.append(expr.attr)
        expr = expr.value
    if not isinstance(expr, ast.Name):
        return None
    if expr.id == "lfdpso_pin":
        head = "lfdpso_pin"
    elif chain and expr.id in VARIABLES and expr.id not in (names or {}):
        head = VARIABLES[expr.id]
    elif names is not None:
        head = names.get(expr.id)
    else:
        obj = getattr(lfdpso_pin, expr.id, None)
        library = expr.id in SUBPACKAGES or (obj is not None and not inspect.ismodule(obj))
        head = f"lfdpso_pin.{expr.id}" if library else None
    return None if head is None else ".".join([head, *reversed(chain)])


def _check_call(call: ast.Call, dotted: str, defaults: list | None = None) -> str | None:
    """Why ``call`` does not bind to the signature of ``dotted`` (or, with a ``defaults`` list, gives another
    default than the real one for a literal keyword: each default compared is appended to the list);
    None if it does or cannot be told."""
    if any(isinstance(a, ast.Starred) for a in call.args) or any(k.arg is None for k in call.keywords):
        return None
    try:
        fn = _resolve(dotted)
        sig = inspect.signature(fn)
    except (ImportError, AttributeError) as exc:
        return f"{dotted}: {exc}"
    except (TypeError, ValueError):
        return None
    args = [None] * len(call.args)
    if inspect.isfunction(fn) and "." in dotted and inspect.isclass(_resolve(dotted.rsplit(".", 1)[0])):
        first = next(iter(sig.parameters), None)
        if first == "self":  # an unbound method written as Class.method(...) in the docs: supply self
            args = [None, *args]
    try:
        sig.bind_partial(*args, **{k.arg: None for k in call.keywords})
    except TypeError as exc:
        return f"{dotted}: `{ast.unparse(call)}`: {exc}"
    if defaults is not None:
        for k in call.keywords:
            try:
                value = ast.literal_eval(k.value)
            except ValueError:
                continue
            p = sig.parameters.get(k.arg)
            if value is not Ellipsis and p is not None and p.default is not inspect.Parameter.empty:
                defaults.append(f"{dotted}.{k.arg}")
                if p.default != value:
                    return f"{dotted}: {k.arg}={value!r} in the docs, {p.default!r} in the code"
    return None


def _calls_in_blocks():
    """(doc, call, dotted) for every library call in the docs' Python blocks, tested or not."""
    for doc, text in TEXT.items():
        for lang, code in FENCED.findall(text):
            if lang != "python":
                continue
            tree = ast.parse(code)  # a block that does not even parse is a wrong sentence
            names = {}
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lfdpso_pin"):
                    names.update({a.asname or a.name: f"{node.module}.{a.name}" for a in node.names})
            for node in ast.walk(tree):
                if isinstance(node, ast.Call):
                    dotted = _library_name(node.func, names)
                    if dotted:
                        yield doc, node, dotted


def _units(text: str) -> list[str]:
    """The prose of a document by paragraph (joined into one line), a table by row."""
    units = []
    for para in re.split(r"\n\s*\n", _prose(text)):
        lines = para.splitlines()
        units += lines if lines and lines[0].startswith("|") else [" ".join(lines)]
    return units


def _calls_in_prose():
    """(doc, call, dotted, in_api_table) for every library call written inline, as ``Name(...)``.

    A method written alone (``.plan(goal, start=None)``) belongs to the class written last before it in
    the same paragraph or table row that has it. ``\\|`` (a table's escaped bar) reads as ``|``."""
    for doc, text in TEXT.items():
        for unit in _units(text):
            classes = []  # the library's classes named so far in this unit, last first
            for span in SPAN.findall(unit):
                span = span.replace("\\|", "|")
                named = re.match(r"[A-Za-z_][\w.]*", span)
                try:
                    dotted = named and _library_name(ast.parse(named[0].rstrip("."), mode="eval").body, None)
                    obj = dotted and _resolve(dotted)
                except (SyntaxError, ImportError, AttributeError):
                    obj = None
                if inspect.isclass(obj):
                    classes.insert(0, (dotted, obj))
                method = re.match(r"\.(\w+)\(", span)
                if method:
                    owner = next((d for d, c in classes if hasattr(c, method[1])), None)
                    if owner is None:
                        yield doc, None, f"`{span}`: no class named before it has {method[1]}", False
                        continue
                    span = owner + span
                span = re.sub(r",\s*\.\.\.\s*\)$", ")", span)  # `f(a, b=1, ...)`: more arguments, not an Ellipsis
                try:  # an expression, or a statement (`for r in plan_batch(problems): ...`)
                    tree = ast.parse(span, mode="exec")
                except SyntaxError:
                    continue
                for node in ast.walk(tree):
                    if isinstance(node, ast.Call) and (dotted := _library_name(node.func, None)):
                        yield doc, node, dotted, doc.name == "api.md" and unit.startswith("|")


def test_every_library_call_in_the_docs_binds_to_its_signature():
    problems, n, defaults = [], 0, []
    for doc, call, dotted in _calls_in_blocks():
        n += 1
        if why := _check_call(call, dotted):
            problems.append(f"{doc.name}: {why}")
    for doc, call, dotted, in_table in _calls_in_prose():
        n += 1
        if why := (dotted if call is None else _check_call(call, dotted, defaults if in_table else None)):
            problems.append(f"{doc.name}: {why}")
    assert not problems, "\n".join(problems)
    assert n > 40 and len(defaults) >= 8, (n, defaults)  # the walk finds them


def _cli_options() -> set[str]:
    import argparse

    from lfdpso_pin.app.cli import build_parser

    options, todo = set(), [build_parser()]
    while todo:
        p = todo.pop()
        for action in p._actions:
            options.update(s for s in action.option_strings if s.startswith("--"))
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return options


#: Options the docs name that belong to another program.
FOREIGN_OPTIONS = {"--nbmake": "pytest's nbmake plugin", "--virtual-time-budget": "Chromium"}


def test_every_cli_option_in_the_docs_exists():
    options, named = _cli_options() | set(FOREIGN_OPTIONS), {}
    for doc, text in TEXT.items():
        commands = [s for s in SPAN.findall(_prose(text)) if s.startswith("lfdpso-pin ")]
        for lang, code in FENCED.findall(text):
            if lang == "sh":
                lines = code.replace("\\\n", " ").splitlines()
                commands += [line.split("#")[0] for line in lines if line.startswith("lfdpso-pin")]
        if doc.name != "benchmarks.md":  # there, a bare --flag is a benchmark script's
            commands += [s for s in SPAN.findall(_prose(text)) if s.startswith("--")]
        for command in commands:
            for flag in re.findall(r"(?<![\w-])--[a-z][\w-]*", command):
                named.setdefault(flag, set()).add(doc.name)
    assert len(named) > 30
    unknown = {f: sorted(d) for f, d in named.items() if f not in options}
    assert not unknown, f"options the docs name that lfdpso-pin does not have: {unknown}"


def test_the_layout_page_names_every_module():
    layout = TEXT[ROOT / "docs" / "layout.md"]
    sections = dict(re.findall(r"^## `(\w+)/`[^\n]*\n(.*?)(?=^## |\Z)", layout, re.S | re.M))
    pkg = Path(lfdpso_pin.__file__).parent
    missing = []
    for sub in sorted(p.name for p in pkg.iterdir() if (p / "__init__.py").is_file() and p.name != "urdf"):
        names = set(re.findall(r"^\| `(\w+)` \|", sections.get(sub, ""), re.M))
        for module in sorted(m.stem for m in (pkg / sub).glob("*.py") if m.stem != "__init__"):
            if module not in names:
                missing.append(f"{sub}/{module}.py")
    top = set(re.findall(r"^\| `(\w+)` \|", layout, re.M))
    missing += [f"{m.name}" for m in pkg.glob("*.py") if m.stem not in top]
    assert not missing, f"docs/layout.md does not name: {missing}"


# ---------------------------------------------------------------- generated tables
def _tables():
    """benchmarks/readme_tables.py, loaded from its path (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "benchmarks" / "readme_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # a dataclass reads its module's namespace while it is built
    spec.loader.exec_module(module)
    return sys.modules[spec.name]


PAPER_TABLE = "results/paper/table.md"


def _generated(doc) -> list[tuple[str, str, str]]:
    return re.findall(r"<!-- generated: (\S+)((?: \w+=\S+)*) -->\n(.*?)<!-- end generated -->", TEXT[doc], re.S)


def test_the_paper_table_is_the_demos_output_not_a_copy(tmp_path):
    """docs/benchmarks.md holds the whole table of results/paper/table.md (`make demo`), the README the
    headline rows and columns of it; benchmarks/readme_tables.py puts them there (--check tells drift)."""
    from lfdpso_pin.demos.paper import markdown_table

    full = [body for file, options, body in _generated(ROOT / "docs" / "benchmarks.md") if file == PAPER_TABLE]
    assert len(full) == 1 and full[0].splitlines()[:2] == markdown_table([]).splitlines()
    # The README's headline is the same run's table, cut: the committed cut agrees with the committed whole.
    tables = _tables()
    (headline,) = [(o, b) for f, o, b in _generated(README) if f == PAPER_TABLE]
    assert tables.select(full[0], headline[0]) == headline[1]
    # The splice: a new table.md replaces the block, and only it.
    (tmp_path / "results" / "paper").mkdir(parents=True)
    (tmp_path / PAPER_TABLE).write_text("| a | b |\n|---|---|\n| 1 | 2 |\n| 3 | 4 |\n\nThe paper: ...\n")
    text = "intro\n<!-- generated: results/paper/table.md -->\n| old |\n<!-- end generated -->\nrest\n"
    new, used, missing = tables.splice(text, tmp_path)
    assert new == (
        "intro\n<!-- generated: results/paper/table.md -->\n"
        "| a | b |\n|---|---|\n| 1 | 2 |\n| 3 | 4 |\n<!-- end generated -->\nrest\n"
    )
    assert (used, missing) == ([PAPER_TABLE], [])
    assert tables.splice(new, tmp_path)[0] == new
    cut = "<!-- generated: results/paper/table.md columns=2 rows=2 -->\n<!-- end generated -->\n"
    assert tables.splice(cut, tmp_path)[0] == (
        "<!-- generated: results/paper/table.md columns=2 rows=2 -->\n| b |\n|---|\n| 4 |\n<!-- end generated -->\n"
    )
    with pytest.raises(ValueError, match="rows=3"):
        tables.select("| a |\n|---|\n| 1 |\n", "rows=3")


def test_the_check_compares_every_cell_but_the_timings(tmp_path):
    tables = _tables()
    doc = tmp_path / "doc.md"
    committed = "| run | fitness | goal error [mm] | wall [s] |\n|---|---|---|---|\n| a | 7532.09 | 0.037 | 1.22 |\n"
    doc.write_text(f"<!-- generated: {PAPER_TABLE} -->\n{committed}<!-- end generated -->\n")
    # No file: the check fails (a check without a fresh run compares nothing).
    assert ["not found" in p for p in tables.check(tmp_path, [doc])] == [True]
    (tmp_path / "results" / "paper").mkdir(parents=True)
    (tmp_path / PAPER_TABLE).write_text(committed.replace("1.22", "0.74"))  # another machine's wall time
    assert tables.check(tmp_path, [doc]) == []
    (tmp_path / PAPER_TABLE).write_text(committed.replace("7532.09 | 0.037", "6892.50 | 0.000"))
    problems = tables.check(tmp_path, [doc])
    assert len(problems) == 2 and "'fitness': committed '7532.09', the file says '6892.50'" in problems[0]
    (tmp_path / PAPER_TABLE).write_text(committed + "| b | 1.0 | 0.0 | 1.0 |\n")
    assert "1 rows committed, 2 in the file" in tables.check(tmp_path, [doc])[0]
    # A results/ older than the code is stale: it is not the committed code's output.
    os.utime(tmp_path / PAPER_TABLE, (0, 0))
    assert "run make demo again" in tables.stale([PAPER_TABLE], tmp_path)[0]


@pytest.mark.slow
def test_the_committed_tables_are_what_the_committed_code_prints(tmp_path):
    """The demo's table, run fresh (no figures' pages), against every generated block of the README and docs.

    It fails when a change of the code moves the paper's experiment: then run `make demo` and
    `python benchmarks/readme_tables.py`, and read the new table before committing it."""
    out = tmp_path / "results" / "paper"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "lfdpso_pin", "demo", "paper", "--out", str(out), "--no-html", "--no-progress"]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr
    problems = _tables().check(tmp_path, DOCS)
    assert not problems, "\n".join(problems) + "\nrun make demo, then python benchmarks/readme_tables.py"


def test_the_report_fields_the_docs_read_are_in_a_plans_report():
    """`plan.report.a.b` as the docs write it (a Motion's `report["..."]` aside: its keys are its own)."""
    from lfdpso_pin import MPG, LfdPsoPlanner, Sphere, load_robot, make_demonstrations
    from lfdpso_pin.paper import PAPER_QUERY
    from lfdpso_pin.planning.report import SearchReport

    paths = {m.rstrip(".") for text in TEXT.values() for m in re.findall(r"(?<!\w)report((?:\.\w+)+)", text)}
    assert {".collision_free", ".result_stage", ".search", ".goal.position_error_m"} <= paths
    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    planner = LfdPsoPlanner(robot, MPG().fit(None, demos), [Sphere((0.15, -0.01, -0.05), 0.04)], space="joint")
    report = planner.plan(PAPER_QUERY, seed=0).report
    missing = []
    for path in sorted(paths):
        obj = report
        for name in path.strip(".").split("."):
            if obj is None:  # a record the plan does not have (the search did not run): check its class
                obj = SearchReport
            if not hasattr(obj, name) and name not in getattr(obj, "__dataclass_fields__", {}):
                missing.append(path)
                break
            obj = getattr(obj, name, None)
    assert not missing, f"the docs read report fields a plan does not have: {missing}"


def test_every_repository_file_the_docs_name_exists():
    """`benchmarks/bench_mbm.py`, `urdf/paper_arm.urdf`, `python benchmarks/bench_x.py --flag`: each file is there."""
    named = {}
    for doc, text in TEXT.items():
        for span in SPAN.findall(text):
            for path in re.findall(r"(?<![\w/.])((?:benchmarks|tests|demos|urdf|docs|notebooks|\.ci)/[\w./-]+)", span):
                named.setdefault(path.rstrip("."), set()).add(doc.name)
        for match in re.findall(r"bench_\w+\.py", text):  # `cd benchmarks && python bench_requests.py`
            named.setdefault(f"benchmarks/{match}", set()).add(doc.name)
    assert len(named) > 20
    missing = {p: sorted(d) for p, d in named.items() if not (ROOT / p).exists()}
    assert not missing, f"the docs name files the repository does not have: {missing}"
