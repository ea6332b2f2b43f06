"""The import layers of lqempc, enforced over the AST (imports inside functions included).

Each top-level module or package of ``lqempc`` belongs to one layer, bottom to top below; a module may import
from its own layer and those beneath. The imports that still run up a layer are listed in :data:`UPWARD`, each
with the change that removes it (issue 32): the test fails on any other upward import, and on an entry of
:data:`UPWARD` that no longer exists (remove it from the list when its tie is cut), so the list only shrinks.
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent / "lqempc"

LAYERS = {  # bottom to top
    "core": ["exceptions", "status", "results", "jsonable", "wording", "noise", "buffered", "options", "cache",
             "_compat", "plotting", "fixed_point", "systems", "sx_eval", "multipliers", "compiled"],
    "model": ["problem", "model_parts", "discretize", "evaluation", "scaling", "stage_nlp", "solution", "layout",
              "models"],
    "steady": ["steady_state"],
    "lq": ["lq", "riccati", "convexity", "convexify", "dissipativity", "euler_lagrange", "active_set", "qp",
           "qp_assembly", "qp_backends", "uniqueness"],
    "ocp": ["nlp", "nlp_derivatives", "backends", "chain", "fatrop", "recall", "ocp", "newton", "newton_stages",
            "newton_step", "stage_rows", "newton_rows", "newton_batch", "newton_fused", "newton_fused_rows"],
    "analysis": ["checks", "assumptions", "compare", "invariance", "invariant_planes", "plane_proofs", "turnpike"],
    "loops": ["closed_loop", "horizon", "sweep", "parallel", "reachable"],
    "periodic": ["periodic"],
    "report": ["report"],
    "study": ["reproduce", "survey", "study", "figures"],
    "interop": ["interop"],
    "cli": ["cli"],
}

#: (importer, imported) pairs that still run up a layer, and how each goes
UPWARD = {
    ("steady_state", "lq"): "the polish's active set: stage derivatives at a point move to the model layer",
    ("riccati.solutions", "newton"): "the LQ-OCP's Newton method: registered by ocp as an LQ backend",
    ("lq", "interop"): "LQApproximation.to_statespace: a function of interop, the method a shim",
    ("model_parts", "interop.dompc"): "EconomicOCP.from_do_mpc: interop.from_do_mpc, the method a shim",
    ("model_parts", "periodic.lift"): "EconomicOCP.lift: periodic.lift, the method a shim",
    ("assumptions", "interop.frames"): "to_frame: result records, frames on records only",
    ("compare", "interop.frames"): "to_frame: result records, frames on records only",
    ("sweep", "interop.frames"): "to_frame: result records, frames on records only",
    ("checks", "periodic.witness"): "periodic splits: orbit search and witness below the analyses",
    ("closed_loop", "periodic.closed_loop"): "periodic splits: its closed loop above the loops",
    ("ocp", "periodic.schemes"): "periodic splits: time-varying schemes registered by periodic",
    ("periodic.study", "report.format"): "report.format is formatting: into core",
}


def _modules() -> dict:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(mods: dict) -> dict:
    graph = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    b = ".".join(base + ([node.module] if node.module else []))
                else:
                    b = node.module or ""
                targets = [f"{b}.{a.name}" if f"{b}.{a.name}" in mods else b for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            deps |= {t for t in targets if t in mods and t != name}
        graph[name] = deps
    return graph


def _layer(name: str) -> int:
    parts = name.split(".")
    if len(parts) == 1:
        return len(LAYERS)  # the package's __init__: the top
    for i, members in enumerate(LAYERS.values()):
        if parts[1] in members:
            return i
    raise AssertionError(f"{name}: in no layer of tests/test_layers.py (add it to one)")


def _short(name: str) -> str:
    return name[len("lqempc."):]


def test_every_module_has_a_layer():
    for name in _modules():
        _layer(name)


def test_no_import_runs_up_a_layer_except_the_listed_ones():
    graph = _imports(_modules())
    up = {(_short(m), _short(d)) for m, ds in graph.items() for d in ds
          if d != "lqempc" and _layer(d) > _layer(m)}
    new = sorted(up - set(UPWARD))
    gone = sorted(set(UPWARD) - up)
    assert not new, f"imports up a layer: {new}"
    assert not gone, f"cut ties still listed in UPWARD (remove them): {gone}"


def test_the_layer_checker_sees_an_upward_import(tmp_path):
    """The checker itself, on two files written here: an import inside a function of the model layer into the
    loops layer is found and is upward; a relative import of a sibling package's module resolves."""
    (tmp_path / "problem.py").write_text("def f():\n    from .closed_loop import simulate_closed_loop\n")
    (tmp_path / "closed_loop.py").write_text("from . import problem\nimport numpy\n")
    mods = {"lqempc.problem": tmp_path / "problem.py", "lqempc.closed_loop": tmp_path / "closed_loop.py"}
    graph = _imports(mods)
    assert graph == {"lqempc.problem": {"lqempc.closed_loop"}, "lqempc.closed_loop": {"lqempc.problem"}}
    assert _layer("lqempc.closed_loop") > _layer("lqempc.problem")
