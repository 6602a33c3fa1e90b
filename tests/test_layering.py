"""The package layering of DESIGN §4: library stages free of the simulator and the CLI, no import circle."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import spartn

ROOT = Path(spartn.__file__).parent
LIBRARY = ("spartn.data", "spartn.poses", "spartn.nerf", "spartn.augment", "spartn.policy")
#: What a user with real demonstrations must never load by importing a library stage.
FORBIDDEN = ("pybullet", "spartn.sim", "spartn.envs", "spartn.cli", "spartn.bench", "spartn.eval", "spartn.experiments",
             "ray", "robosuite", "mujoco")
#: Layers above the library stages, which no library module may import, at module level or inside a function.
ABOVE = ("spartn.sim", "spartn.envs", "spartn.eval", "spartn.bench", "spartn.experiments", "spartn.cli")
#: The one sanctioned exception: the oracle synthesizer (DESIGN §4, "synthesizers (nerf | homography | oracle)")
#: renders with the simulator, imported inside its ``fit`` only when a benchmark demo asks for it.
ALLOWED = {("spartn.augment.synthesizers", "spartn.sim.benchmarks"),  # the demo's own simulator (issue 25)
           # and its twin for labels: the `expert` label rule re-plans with the simulator's expert (issue 17)
           ("spartn.augment.synthesizers", "spartn.sim.labels")}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """{module: spartn modules it imports}, from every ``import``/``from … import`` anywhere in its source
    (module level and inside functions). ``from pkg import name`` counts as importing ``pkg.name`` when that is
    a module, else ``pkg``."""
    modules = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")
                    anchor = anchor[: len(anchor) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                for a in node.names:
                    deps.add(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component with more than one module (Tarjan), each as a sorted list."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _under(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


@pytest.mark.parametrize("stage", LIBRARY)
def test_library_stage_imports_nothing_above_it(stage):
    """A fresh interpreter imports the stage; neither the simulator, nor the CLI, nor Ray comes along."""
    code = (f"import sys, json; import {stage}; "
            f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"('pybullet', 'ray', 'robosuite', 'mujoco', 'spartn'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          cwd=ROOT.parent)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert stage in loaded
    assert [m for m in loaded if _under(m, FORBIDDEN)] == []


def test_no_library_module_imports_a_layer_above():
    """Lazy (function-level) imports count too: only the oracle synthesizer may reach the simulator."""
    graph = import_graph()
    wrong = sorted((m, d) for m, deps in graph.items() if _under(m, LIBRARY) for d in deps
                   if _under(d, ABOVE) and (m, d) not in ALLOWED)
    assert wrong == []


def test_import_graph_has_no_cycle():
    assert find_cycles(import_graph()) == []


def test_graph_parser_sees_lazy_imports_and_cycles():
    """The checks above can fail: the parser finds a function-level import and a two-module circle."""
    graph = import_graph()
    assert "spartn.sim.benchmarks" in graph["spartn.augment.synthesizers"]  # imported inside OracleSynthesizer.fit
    assert "spartn.experiments.cache" in graph["spartn.experiments.report"]  # imported inside a function
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_external_simulator_adapter_stays_beside_the_benchmark():
    """``spartn.envs`` (robosuite, issue 25) is a simulator stage beside ``spartn.sim``: it builds on geometry and
    data only, so it neither needs PyBullet nor is needed by the PyBullet benchmark."""
    graph = import_graph()
    envs = {m for m in graph if _under(m, ("spartn.envs",))}
    assert "spartn.envs.robosuite" in envs
    wrong = sorted((m, d) for m in envs for d in graph[m]
                   if _under(d, ("spartn.sim", "spartn.eval", "spartn.bench", "spartn.experiments", "spartn.cli")))
    assert wrong == []
