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
