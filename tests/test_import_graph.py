"""The package's import graph: no module imports one that imports it back.

Every ``import`` statement counts, at module level or inside a function (a
function-level import that closes a cycle only hides it). The graph is read
from the source with ``ast``, not by importing.
"""
import ast
import subprocess
import sys
from pathlib import Path

import sigp_torch

ROOT = Path(sigp_torch.__file__).resolve().parent

#: The one cycle left: the simulator's scenario registry (``scenarios`` registers the kinds
#: of ``scenarios_reactive`` / ``scenario_loading`` / ``replay``, which subclass or read
#: ``Scenario``; ``unwinnable`` checks layouts with the harness). A cycle may not reach
#: beyond these modules, and no new one may appear.
KNOWN_SIM_CYCLE = {f"sigp_torch.sim.{m}" for m in
                   ("episode", "harness", "replay", "scenario_loading", "scenarios", "scenarios_reactive",
                    "unwinnable")}


def _modules():
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _targets(mods, name, node):
    package = name if mods[name].name == "__init__.py" else name.rsplit(".", 1)[0]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    if node.level:
        base = package.split(".")[: len(package.split(".")) - node.level + 1]
        base = ".".join(base + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    found = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        if sub in mods:
            found.append(sub)
        elif base in mods:
            found.append(base)
    return found


def import_graph():
    mods = _modules()
    graph = {m: set() for m in mods}
    for name, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[name].update(t for t in _targets(mods, name, node) if t != name)
    return graph


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(comp)
    return out


def test_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [{"a", "b", "c"}]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_planner_checkpoint_and_export_have_no_import_cycle():
    graph = import_graph()
    assert "sigp_torch.checkpoint_format" in graph["sigp_torch.planner"]
    assert "sigp_torch.planner" in graph["sigp_torch.checkpoint"]
    assert "sigp_torch.planner" not in graph["sigp_torch.checkpoint_format"]
    assert "sigp_torch.export" not in graph["sigp_torch.export_aoti"]
    assert "sigp_torch.evaluate" not in graph["sigp_torch.evaluate_plots"]
    for comp in cycles(graph):
        assert comp <= KNOWN_SIM_CYCLE, f"import cycle {sorted(comp)}"


def test_planner_loads_checkpoints_without_the_checkpoint_module():
    code = ("import sys; from sigp_torch.planner import SIGPPlanner; p = SIGPPlanner.from_checkpoint(None); "
            "print('sigp_torch.checkpoint' in sys.modules, type(p).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "SIGPPlanner"]
