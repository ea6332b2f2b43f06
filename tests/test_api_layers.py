"""The import layers of lqempc, enforced over the AST (imports inside functions included).

Each top-level module or package of ``lqempc`` belongs to one layer, bottom to top below; a module may import
from its own layer and those beneath. The only imports that run up a layer are the two documented shims of :data:`UPWARD`: the test fails on any
other upward import, and on an entry of :data:`UPWARD` that no longer exists, so the list only shrinks.
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent / "lqempc"

LAYERS = {  # bottom to top: the packages of lqempc (and its few top-level modules)
    "core": ["core", "exceptions", "status", "options", "noise", "plotting", "_compat", "_legacy"],
    "model": ["model", "models"],
    "steady": ["steady"],
    "lq": ["lq"],
    "ocp": ["ocp"],
    "analysis": ["analysis"],
    "loops": ["loops"],
    "outlook": ["outlook"],
    "periodic": ["periodic"],
    "report": ["report"],
    "study": ["study"],
    "interop": ["interop"],
    "cli": ["cli"],
}

#: (importer, imported) pairs that run up a layer: the two documented shims, constructors of a higher layer kept
#: as methods of EconomicOCP for one release (issue 32); every other call upward goes through lqempc.core.hooks
UPWARD = {
    ("model.parts", "interop.dompc"): "EconomicOCP.from_do_mpc: a shim of lqempc.interop.from_do_mpc",
    ("model.parts", "periodic.lift"): "EconomicOCP.lift: a shim of lqempc.periodic.lift",
}


def _modules() -> dict:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _is_type_checking(test) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(mods: dict) -> dict:
    graph = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        tree = ast.parse(f.read_text())
        typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node.test)
                       for stmt in node.body for n in ast.walk(stmt)}
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue  # ``if TYPE_CHECKING:`` blocks are never run: annotations only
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
    raise AssertionError(f"{name}: in no layer of tests/test_api_layers.py (add it to one)")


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
    loops layer is found and is upward; a relative import across packages (``..``) resolves."""
    (tmp_path / "problem.py").write_text("def f():\n    from ..loops.closed_loop import simulate_closed_loop\n")
    (tmp_path / "closed_loop.py").write_text("from ..model import problem\nimport numpy\n")
    (tmp_path / "__init__.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                          "    from ..loops import closed_loop\n")
    mods = {"lqempc.model.problem": tmp_path / "problem.py", "lqempc.loops.closed_loop": tmp_path / "closed_loop.py",
            "lqempc.model": tmp_path / "__init__.py"}
    graph = _imports(mods)
    assert graph["lqempc.model.problem"] == {"lqempc.loops.closed_loop"}
    assert graph["lqempc.loops.closed_loop"] == {"lqempc.model.problem"}
    assert graph["lqempc.model"] == set()  # an annotation-only import is no import
    assert _layer("lqempc.loops.closed_loop") > _layer("lqempc.model.problem")


def test_no_import_circle():
    """No two modules import each other, directly or through others, outside the listed upward ties: the graph
    without the :data:`UPWARD` edges has no cycle (Tarjan's strongly connected components, by hand: a few
    lines, no dependency for one test)."""
    graph = _imports(_modules())
    graph = {m: {d for d in ds if d != "lqempc" and (_short(m), _short(d)) not in UPWARD}
             for m, ds in graph.items() if m != "lqempc"}
    index, low, stack, on, sccs = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            sccs.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    circles = sorted(sorted(c) for c in sccs if len(c) > 1)
    assert not circles, f"import circles: {circles}"


def test_few_modules_at_the_top_and_none_too_long():
    top = sorted(f.stem for f in ROOT.glob("*.py"))
    assert len(top) <= 12, top
    long = {str(f.relative_to(ROOT)): n for f in ROOT.rglob("*.py")
            if (n := len(f.read_text().splitlines())) > 600 and f.parent.name != "models"}
    assert not long, f"modules over 600 lines (built-in model data excepted): {long}"


def test_tests_are_named_by_package():
    """``tests/`` mirrors the packages: each test file is ``test_<package>[_<module>].py`` (``api`` and ``docs``
    for the public surface and the documentation), so a change's tests are found next to it."""
    packages = {m for members in LAYERS.values() for m in members if not m.startswith("_")} | {"api", "docs"}
    tests = sorted(p.stem for p in (ROOT.parent / "tests").glob("test_*.py"))
    stray = [t for t in tests if not any(t == f"test_{p}" or t.startswith(f"test_{p}_") for p in packages)]
    assert not stray, stray
