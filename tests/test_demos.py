"""Every script in demos/ runs (quick mode), through the CLI and directly, and uses the public API only."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfdpso_pin import Plan

DEMOS = Path(__file__).resolve().parent.parent / "demos"
QUICK = ["--particles", "10", "--iterations", "3", "--no-progress", "--no-html"]
SCRIPTS = sorted(p for p in DEMOS.glob("*.py") if p.name != "__init__.py")


def test_every_demo_is_listed():
    assert {p.stem for p in SCRIPTS} >= {"paper", "panda"}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_demo_uses_public_api_only(script):
    tree = ast.parse(script.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lfdpso_pin"):
            assert not any(part.startswith("_") for part in node.module.split(".")), node.module
            assert not any(a.name.startswith("_") for a in node.names), [a.name for a in node.names]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_demo_runs_quick(script, tmp_path):
    out = tmp_path / script.stem
    r = subprocess.run(
        [sys.executable, str(script), "--out", str(out), *QUICK], capture_output=True, text=True, timeout=900
    )
    assert r.returncode == 0, r.stderr
    plan = Plan.load(out / "plan.npz")
    assert np.all(np.isfinite(plan.q))
    assert list(out.glob("*.png")), "the demo wrote no figure"


def test_cli_demo_runs_the_shipped_script(tmp_path):
    out = tmp_path / "paper"
    r = subprocess.run(
        [sys.executable, "-m", "lfdpso_pin", "demo", "paper", "--out", str(out), *QUICK],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    table = (out / "table.md").read_text()
    assert "eq. (14)" in table and "7935.99" in table
