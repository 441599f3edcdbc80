"""The package's import graph: no module imports one that imports it back.

Every ``import`` statement counts, at module level or inside a function (a
function-level import that closes a cycle only hides it). The graph is read
from the source with ``ast``, not by importing. The one exception is the body
of a module-level ``if __name__ == "__main__":``: it runs only in the script
``python -m MODULE`` (a module object of its own, ``__main__``, that nothing
imports), so its imports are edges of a node ``MODULE:__main__``; such a block
may only hand over to the ``sigp`` command line (a test checks that).
"""
import ast
import subprocess
import sys
from pathlib import Path

import sigp_torch

ROOT = Path(sigp_torch.__file__).resolve().parent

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


def _is_main_guard(node):
    t = node.test if isinstance(node, ast.If) else None
    return (isinstance(t, ast.Compare) and isinstance(t.left, ast.Name) and t.left.id == "__name__"
            and len(t.comparators) == 1 and isinstance(t.comparators[0], ast.Constant)
            and t.comparators[0].value == "__main__")


def main_blocks(tree):
    """The module-level ``if __name__ == "__main__":`` statements of a parsed module."""
    return [node for node in tree.body if _is_main_guard(node)]


def import_graph():
    mods = _modules()
    graph = {m: set() for m in mods}
    for name, path in mods.items():
        tree = ast.parse(path.read_text())
        script = {id(n) for block in main_blocks(tree) for n in ast.walk(block)}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                owner = f"{name}:__main__" if id(node) in script else name
                graph.setdefault(owner, set()).update(t for t in _targets(mods, name, node) if t != name)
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

def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 50 and any(graph.values())  # the graph was read (not an empty walk)
    found = cycles(graph)
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(sorted(c)) for c in found)


def test_scenario_layers_import_only_downwards():
    """The scenario registry's layers: base <- kinds <- registry <- loading <- the public face."""
    graph = import_graph()
    sim = "sigp_torch.sim."
    base = graph[sim + "scenario_base"]
    assert not {t for t in base if t.startswith(sim) and t != sim + "scenario_blocks"}
    for kind in ("scenarios_crowdnav", "replay", "scenarios_reactive"):
        assert sim + "scenario_base" in graph[sim + kind]
        assert not {sim + m for m in ("scenarios", "scenario_registry", "scenario_loading")} & graph[sim + kind]
    assert sim + "scenario_registry" in graph[sim + "scenario_loading"]
    assert sim + "scenario_loading" not in graph[sim + "scenario_registry"]
    assert sim + "scenarios" not in graph[sim + "scenario_loading"]


def test_planner_loads_checkpoints_without_the_checkpoint_module():
    code = ("import sys; from sigp_torch.planner import SIGPPlanner; p = SIGPPlanner.from_checkpoint(None); "
            "print('sigp_torch.checkpoint' in sys.modules, type(p).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "SIGPPlanner"]


def test_script_blocks_only_hand_over_to_the_sigp_command_line():
    """A ``python -m MODULE`` block imports nothing but :mod:`sigp_torch.cli` (or nothing at all)."""
    graph = import_graph()
    scripts = {k: v for k, v in graph.items() if k.endswith(":__main__")}
    assert "sigp_torch.export:__main__" in scripts and "sigp_torch.sim.unwinnable:__main__" in scripts
    for name, targets in scripts.items():
        assert targets <= {"sigp_torch.cli"}, f"{name} imports {sorted(targets)}"


def test_main_guard_finder():
    tree = ast.parse("import a\nif __name__ == '__main__':\n    import b\nif x == '__main__':\n    import c\n")
    blocks = main_blocks(tree)
    assert len(blocks) == 1 and isinstance(blocks[0].body[0], ast.Import) and blocks[0].body[0].names[0].name == "b"
