"""The flat module paths of releases before the subpackages, kept importable as aliases.

``import lfdpso_pin.reactive`` (and ``from lfdpso_pin.reactive import ...``, ``from lfdpso_pin import
reactive``, ``lfdpso_pin.reactive.X``) gives the very module that lives at its new home,
``lfdpso_pin.planning.reactive``: one module object under two names, so that a setting changed through
one path is seen through the other. Only the public modules are aliased; the private ones (a leading
underscore) were never part of the API.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

# old path (under lfdpso_pin) -> new path (under lfdpso_pin)
ALIASES = {
    "robot": "world.robot",
    "obstacles": "world.obstacles",
    "goals": "world.goals",
    "collision": "world.collision",
    "scene": "world.scene",
    "moveit": "world.moveit",
    "demonstrations": "learning.demonstrations",
    "dmp": "learning.dmp",
    "generalization": "learning.generalization",
    "lfd": "learning.lfd",
    "sampling": "learning.sampling",
    "modification": "optimize.modification",
    "fitness": "optimize.fitness",
    "swarm": "optimize.swarm",
    "polish": "optimize.polish",
    "search": "optimize.search",
    "plans": "planning.plans",
    "planner": "planning.planner",
    "reactive": "planning.reactive",
    "sim": "planning.sim",
    "plot": "viz.plot",
    "paper": "app.paper",
    "batch": "app.batch",
    "cli": "app.cli",
}
PACKAGE = __name__.rpartition(".")[0]


class _AliasLoader(importlib.abc.Loader):
    """Hands the import system the module at its new path (``exec_module`` then has nothing to run)."""

    home: tuple = (None, None)

    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        self.home = (module.__spec__, module.__loader__)
        return module

    def exec_module(self, module):
        # The import system stamps the alias's spec on the module; it keeps its own, so that
        # importlib.reload and pickling by reference see the module where it lives.
        module.__spec__, module.__loader__ = self.home


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        head, _, tail = fullname.rpartition(".")
        if head != PACKAGE or tail not in ALIASES:
            return None
        return importlib.util.spec_from_loader(fullname, _AliasLoader(f"{PACKAGE}.{ALIASES[tail]}"))


def install() -> None:
    """Put the finder on ``sys.meta_path`` once (a reload of the package does not add a second)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())


def module(name: str):
    """``lfdpso_pin.<name>`` for an aliased name (the package's ``__getattr__``), else AttributeError."""
    if name not in ALIASES:
        raise AttributeError(f"module {PACKAGE!r} has no attribute {name!r}")
    return importlib.import_module(f"{PACKAGE}.{name}")
