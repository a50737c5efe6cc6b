"""The package's import structure: no import cycles between its modules, and light
modules that stay light (no Dask behind the executor registry, nothing heavy behind
``import tradespace.pipeline``).

The graph is built statically with ``ast`` from every ``import`` / ``from … import``
statement of every module of ``tradespace``, at module level and inside functions
(imports deferred into functions still make a cycle of dependencies). ``from pkg import
name`` counts as importing ``pkg.name`` when that is a module, else ``pkg``. A package's
``__init__`` importing its own submodules is normal: importing ``a.x`` adds no edge to
``a``, so such an edge is part of a cycle only if some path leads back to ``a``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import tradespace

PACKAGE = Path(tradespace.__file__).resolve().parent

#: Edges (importer, imported) ignored by the cycle check, each an existing cycle in
#: modules outside the pipeline that is being removed separately. Keep this small.
ALLOWED: set[tuple[str, str]] = set()


def module_files() -> dict[str, Path]:
    """Module name → file, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _resolve(name: str, modules: dict) -> str | None:
    """The longest prefix of ``name`` that is a module of the package."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts.pop()
    return None


def imports_of(module: str, path: Path, modules: dict) -> set[str]:
    """The package's modules that ``module`` imports, anywhere in its code."""
    is_package = path.name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                full = ".".join(base + ([node.module] if node.module else []))
            else:
                full = node.module or ""
            targets = [f"{full}.{a.name}" if f"{full}.{a.name}" in modules else full
                       for a in node.names]
        else:
            continue
        for t in targets:
            r = _resolve(t, modules)
            if r is not None and r != module:
                found.add(r)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = module_files()
    return {m: imports_of(m, p, modules) for m, p in modules.items()}


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a path ``[a, b, …, a]``) per strongly connected component with
    more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(comp)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_cycle_in(comp, graph) for comp in components]


def _cycle_in(comp: set[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest cycle through the component's first module (breadth-first)."""
    start = min(comp)
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & comp):
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError("a component without a cycle")  # pragma: no cover


def test_the_graph_sees_relative_deferred_and_from_imports():
    g = import_graph()
    assert "tradespace.pipeline.tasks" in g["tradespace.pipeline.executors.base"]  # ..tasks
    assert "tradespace.store" in g["tradespace.pipeline.run"]          # inside a function
    assert "tradespace.pipeline.tasks" in g["tradespace.cli"]          # from pkg import x
    assert "tradespace.store.layout" in g["tradespace.store.check"]    # from . import mod
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [
        ["a", "b", "c", "a"]]
    assert find_cycles({"p": {"p.x"}, "p.x": {"q"}, "q": set()}) == []


def test_no_import_cycles():
    graph = import_graph()
    for a, b in ALLOWED:
        graph[a].discard(b)
    cycles = find_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


#: The layers, each with the layers it may import (besides itself). The physics and the
#: solver know nothing of study files, the store, the pipeline or the reports; the study
#: layer knows no solver; the store no physics beyond the study's parameters; the docs
#: generator reads the study and store registries.
LAYERS = {
    "model": set(),
    "ocp": {"model"},
    "betts": {"model", "ocp"},
    "study": {"model"},
    "store": {"model", "study"},
    "pipeline": {"model", "ocp", "study", "store"},
    "report": {"model", "ocp", "study", "store", "pipeline"},
    "api": {"model", "ocp", "study", "store", "pipeline", "report"},
    "docgen": {"model", "study", "store"},
    "cli": {"model", "ocp", "betts", "study", "store", "pipeline", "report", "api"},
}


def layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "cli"   # the package's own __init__: the top


def test_every_module_is_in_a_layer():
    assert {layer_of(m) for m in module_files()} <= set(LAYERS)


def test_layers_import_only_downwards():
    bad = []
    for importer, imported in sorted(import_graph().items()):
        a = layer_of(importer)
        for b_mod in sorted(imported):
            b = layer_of(b_mod)
            if b != a and b not in LAYERS[a]:
                bad.append(f"{importer} ({a}) imports {b_mod} ({b})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_the_layer_check_sees_a_violation():
    assert layer_of("tradespace.model.aero") == "model"
    assert "study" not in LAYERS["model"] and "pipeline" not in LAYERS["ocp"]


def _modules_after(statement: str) -> set[str]:
    code = f"import sys\n{statement}\nprint('\\n'.join(sorted(sys.modules)))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    return set(res.stdout.split())


def _heavy(mods: set[str], prefixes: tuple[str, ...]) -> list[str]:
    return sorted(m for m in mods if any(m == p or m.startswith(p + ".") for p in prefixes))


def test_the_executor_registry_does_not_import_dask():
    mods = _modules_after("import tradespace.pipeline.executors.base")
    assert "tradespace.pipeline.executors.base" in mods
    assert not _heavy(mods, ("dask", "distributed", "tradespace.pipeline.executors.dask"))


def test_the_pipeline_package_and_cli_are_light():
    heavy = ("casadi", "dask", "distributed", "tradespace.ocp")
    mods = _modules_after("import tradespace.pipeline")
    assert not _heavy(mods, heavy + ("numpy",))
    mods = _modules_after("import tradespace.cli")
    assert not _heavy(mods, heavy)


def test_the_package_is_light_and_lists_its_api():
    mods = _modules_after("import tradespace")
    assert not _heavy(mods, ("casadi", "dask", "numpy", "pandas", "tradespace.api"))
    code = "import tradespace as ts; print(' '.join(dir(ts))); print(ts.Study.__module__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.splitlines()
    assert {"Study", "solve", "load_study", "StudyError"} <= set(out[0].split())
    assert out[1] == "tradespace.api"
