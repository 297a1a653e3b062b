"""The README's code blocks marked ``<!-- readme-test: NAME -->`` run as written, in a fresh folder."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = dict(re.findall(r"<!-- readme-test: ([\w-]+) -->\n```python\n(.*?)```", README.read_text(), re.S))


def test_the_pinocchio_section_is_tested():
    assert "pinocchio-project" in BLOCKS


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_readme_block_runs(name, tmp_path):
    script = tmp_path / f"{name}.py"
    script.write_text(BLOCKS[name])
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "plan.npz").is_file() and (tmp_path / "scene.html").is_file()


def _readme_tables():
    """benchmarks/readme_tables.py, loaded from its path (benchmarks/ is not a package)."""
    import importlib.util

    path = README.parent / "benchmarks" / "readme_tables.py"
    spec = importlib.util.spec_from_file_location("readme_tables", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_paper_table_is_the_demos_output_not_a_copy(tmp_path):
    """The README's paper table is a block generated from results/paper/table.md (`make demo`), with the
    columns the demo writes; benchmarks/readme_tables.py puts the file's table there (--check tells drift)."""
    from lfdpso_pin.demos.paper import markdown_table

    generated = dict(re.findall(r"<!-- generated: (\S+) -->\n(.*?)<!-- end generated -->", README.read_text(), re.S))
    assert "results/paper/table.md" in generated
    assert generated["results/paper/table.md"].splitlines()[:2] == markdown_table([]).splitlines()
    # The splice: a new table.md replaces the block, and only it.
    tables = _readme_tables()
    (tmp_path / "results" / "paper").mkdir(parents=True)
    (tmp_path / "results" / "paper" / "table.md").write_text("| a | b |\n|---|---|\n| 1 | 2 |\n\nThe paper: ...\n")
    text = "intro\n<!-- generated: results/paper/table.md -->\n| old |\n<!-- end generated -->\nrest\n"
    new, used, missing = tables.splice(text, tmp_path)
    assert new == (
        "intro\n<!-- generated: results/paper/table.md -->\n"
        "| a | b |\n|---|---|\n| 1 | 2 |\n<!-- end generated -->\nrest\n"
    )
    assert (used, missing) == (["results/paper/table.md"], [])
    assert tables.splice(new, tmp_path)[0] == new
