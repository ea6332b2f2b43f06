"""The module paths of the last release, kept importable for one release with a ``DeprecationWarning``.

Until 0.1 every module sat at the top of ``lqempc`` (``lqempc.steady_state``, ``lqempc.newton_fused``, …); they
now live in packages by pipeline stage (see the architecture page). ``import lqempc.qp`` still works: it warns,
naming the new path, and gives the very module object of ``lqempc.lq.qp.solver`` (so a patch or an ``isinstance``
through the old path acts on the real module). ``lqempc.lq`` and ``lqempc.ocp`` keep their names: they are the
packages now, and their old contents stay reachable as their attributes.

Notes
-----
The finder sits first on :data:`sys.meta_path` and answers only for the old names listed in :data:`MOVED` (and
the submodules of an old package, e.g. ``lqempc.riccati.dare``). It is written by hand because the import system
offers aliases only through a finder: ``sys.modules`` entries made in advance would import every module at
``import lqempc`` and could not warn.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: old top-level module of ``lqempc`` -> its path now, under ``lqempc``
MOVED = {
    "active_set": "lq.active_set", "assumptions": "analysis.assumptions", "backends": "ocp.backends",
    "buffered": "core.buffered", "cache": "core.cache", "chain": "ocp.chain", "checks": "analysis.checks",
    "closed_loop": "loops.closed_loop", "compare": "analysis.compare", "compiled": "core.compiled",
    "convexify": "lq.convexify", "convexity": "lq.convexity", "discretize": "model.discretize",
    "dissipativity": "lq.dissipativity", "euler_lagrange": "lq.euler_lagrange", "evaluation": "model.evaluation",
    "fatrop": "ocp.fatrop", "figures": "study.figures", "fixed_point": "core.fixed_point",
    "horizon": "loops.horizon", "invariance": "analysis.invariance",
    "invariant_planes": "analysis.invariant_planes", "jsonable": "core.jsonable", "layout": "model.layout",
    "model_parts": "model.parts", "multipliers": "core.multipliers",
    "newton": "ocp.newton.method", "newton_batch": "ocp.newton.batch", "newton_fused": "ocp.newton.fused",
    "newton_fused_rows": "ocp.newton.fused_rows", "newton_rows": "ocp.newton.rows",
    "newton_stages": "ocp.newton.stages", "newton_step": "ocp.newton.step", "nlp": "ocp.nlp",
    "nlp_derivatives": "ocp.nlp_derivatives", "parallel": "loops.parallel",
    "plane_proofs": "analysis.plane_proofs", "problem": "model.problem", "qp": "lq.qp.solver",
    "qp_assembly": "lq.qp.assembly", "qp_backends": "lq.qp.backends", "reachable": "loops.reachable",
    "recall": "ocp.recall", "reproduce": "study.reproduce", "results": "core.results", "riccati": "lq.riccati",
    "scaling": "model.scaling", "solution": "model.solution", "stage_nlp": "model.stage_nlp",
    "stage_rows": "ocp.newton.stage_rows", "steady_state": "steady.sop", "survey": "study.survey",
    "sweep": "loops.sweep", "sx_eval": "core.sx_eval", "systems": "core.systems", "turnpike": "analysis.turnpike",
    "uniqueness": "lq.uniqueness", "wording": "core.wording",
}


def new_path(fullname: str) -> str | None:
    """The path now of an old module path of ``lqempc`` (None for a path that did not move).

    Examples
    --------
    >>> new_path("lqempc.newton_fused"), new_path("lqempc.riccati.dare"), new_path("lqempc.periodic.lq")
    ('lqempc.ocp.newton.fused', 'lqempc.lq.riccati.dare', None)
    """
    parts = fullname.split(".")
    if len(parts) < 2 or parts[0] != "lqempc" or parts[1] not in MOVED:
        return None
    return ".".join(["lqempc", *MOVED[parts[1]].split("."), *parts[2:]])


def _caller_stacklevel() -> int:
    """The stack level of the first frame outside the import system and this file (for the warning's line)."""
    frame, level = sys._getframe(1), 1
    while frame is not None and (frame.f_code.co_filename.startswith("<frozen")
                                 or frame.f_code.co_filename == __file__
                                 or "importlib" in frame.f_code.co_filename):
        frame, level = frame.f_back, level + 1
    return level


class _LegacyPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finder and loader of the old module paths: each one the module object of its new path."""

    def __init__(self):
        self._specs = {}

    def find_spec(self, fullname, path=None, target=None):
        new = new_path(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        new = new_path(spec.name)
        warnings.warn(f"the module path {spec.name} is deprecated and goes in the next release; import {new}",
                      DeprecationWarning, stacklevel=_caller_stacklevel())
        module = importlib.import_module(new)
        self._specs[spec.name] = module.__spec__  # the import system overwrites it: put it back in exec_module
        return module

    def exec_module(self, module):
        for old, spec in list(self._specs.items()):
            if spec is not None and spec.name == module.__name__:
                module.__spec__ = spec
                del self._specs[old]


def forward_attributes(package: str, module: str):
    """A module-level ``__getattr__`` for ``package`` that reads a name it lacks from ``package.module``.

    ``lqempc.lq`` and ``lqempc.ocp`` were modules and are packages now: their old names (``lqempc.lq.linearize``,
    ``from lqempc.ocp import OCPSolver``) are read from the module that holds them, on first use (importing it in
    the package's ``__init__`` would import the whole layer with any of its subpackages).
    """
    def __getattr__(name):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return getattr(importlib.import_module(f"{package}.{module}"), name)
        except AttributeError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None

    return __getattr__


def install() -> None:
    """Put the finder first on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, _LegacyPaths) for f in sys.meta_path):
        sys.meta_path.insert(0, _LegacyPaths())
