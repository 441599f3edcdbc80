"""Graph passes that make the ``torch.export`` program cheaper to run, every value unchanged.

``torch.export.load(path).module()`` runs the program's graph node by node in
Python, each node an ``OpOverload`` call that costs about 1 us more than the
same call in eager mode, and each ``torch.cond`` (the traceable Cholesky's
retries, before ``numerics._stacked_factor``) about 0.1 ms of Python
dispatch; so the program ran about 1.4x slower than the eager planner
although it ran fewer operators (1,046 against eager's 1,085 at n = 14).
These passes (``optimise``, applied by ``export.export_program``) remove
the nodes whose result is known at export:

``fold_constants``
    Nodes that read only the program's buffers (the trained parameters) and
    literals, never an input (the kernel matrices over the fixed history and
    horizon times and their Cholesky factors, the flexibility expansions,
    ``arange``/``eye``/``zeros`` of static sizes, ...), are evaluated once,
    at export, by the same ATen kernels, and each value the rest of the
    graph reads becomes a constant tensor of the program when it is
    contiguous (a non-contiguous one, e.g. an ``expand`` or a transposed
    factor, stays in the graph, computed from the folded tensors it reads),
    so every remaining node sees the values and strides it saw before (up to
    the strides of size-1 dimensions, which no kernel reads); nothing random
    or side-effecting is folded. The
    parameters are thereby baked in: the buffers stay in the program (to be
    read), but writing one of the loaded module's buffers no longer changes
    every value derived from it; re-export instead.
``fold_branches``
    the same inside the branches of a ``torch.cond`` (the program has one:
    the kept goal-frame robot bases or the robot's conditioning,
    ``robot_frame._traced_frame_bases``): a branch node that reads only
    operands the program knows and literals is evaluated once, and its value
    becomes a program constant passed to the ``cond`` as one more operand (a
    branch may hold no tensor of its own, or the program does not serialise).
``drop_noops``
    ``_assert_tensor_metadata`` (a dtype/device check of an intermediate
    that the program's input checks already imply), ``alias`` and ``to``
    to the dtype a tensor already has (both return their input).
``drop_nonzero_bounds``
    the runtime assertions ``0 <= u <= N`` on the row count of a ``nonzero``
    (true by construction under the program's input constraints).
``merge_duplicates``
    a pure node repeated with the same arguments is computed once.

``drop_noops`` and ``merge_duplicates`` also run inside the branches.

All are exact: ``tests/test_export_passes.py`` checks the optimised program
bit-for-bit against the unoptimised one and against ``SIGPPlanner.plan``.

One more step happens when a program is *loaded* for running in Python
(``direct_module``, used by ``export.load`` and ``sigp benchmark``): the
module's graph calls each ATen operator through its ``OpOverload`` object,
whose ``__call__`` is a Python frame in front of the dispatcher entry it
holds; ``direct_module`` binds every such node to that entry (a C-level
``functools.partial`` of ``OpOverload._op``), in the graph and in its
branches, so the same kernels run in the same order with about 1 us less per
node. The saved program is unchanged
(a standard ``ExportedProgram``); only the in-memory module differs.
"""
import copy
import functools
import operator
from typing import Dict, List, Set

import torch
from torch.export import ExportedProgram
from torch.export.graph_signature import ExportGraphSignature, InputKind, InputSpec, TensorArgument
from torch.fx import Node

_aten = torch.ops.aten


def _pure(node: Node) -> bool:
    """A node whose value depends only on its arguments (foldable when they are known)."""
    if node.op != "call_function":
        return False
    t = node.target
    if t is operator.getitem:
        return True
    if not isinstance(t, torch._ops.OpOverload) or t.namespace != "aten":
        return False
    if t is _aten.detach_.default:  # ``torch.tensor(...)`` traces as lift_fresh_copy + detach_ of the copy
        return True
    if t._schema.is_mutable or torch.Tag.nondeterministic_seeded in t.tags:
        return False
    if "empty" in t._schema.name:  # uninitialised memory: not a value
        return False
    return not node.is_impure()


def _rebuild(ep: ExportedProgram, specs: List[InputSpec], constants: Dict) -> ExportedProgram:
    gm = ep.graph_module
    gm.graph.lint()
    gm.recompile()
    sig = ExportGraphSignature(input_specs=specs, output_specs=list(ep.graph_signature.output_specs))
    return ExportedProgram(root=gm, graph=gm.graph, graph_signature=sig, state_dict=ep.state_dict,
                           range_constraints=ep.range_constraints, module_call_graph=ep.module_call_graph,
                           example_inputs=ep.example_inputs, constants=constants, verifiers=ep.verifiers)


def fold_constants(ep: ExportedProgram) -> ExportedProgram:
    """``ep`` with its input-independent nodes evaluated (see the module doc).
    Rewrites ``ep``'s graph in place: use only the returned program."""
    gm = ep.graph_module
    graph = gm.graph
    specs = list(ep.graph_signature.input_specs)
    placeholders = [n for n in graph.nodes if n.op == "placeholder"]
    values = _evaluate(graph, _known_inputs(ep, placeholders), gm)
    computed = {n for n in values if n.op == "call_function"}
    # the folded nodes the rest of the graph reads; non-contiguous values, tuples, non-tensors
    # and outputs among them stay in the graph and pass the need on to their inputs
    need: List[Node] = [i for n in graph.nodes if n not in values for i in n.all_input_nodes if i in computed]
    keep: Set[Node] = set()
    fold: Set[Node] = set()
    while need:
        n = need.pop()
        if n in keep or n in fold:
            continue
        v = values[n]
        if isinstance(v, torch.Tensor) and v.is_contiguous() and not any(u.op == "output" for u in n.users):
            fold.add(n)
        else:
            keep.add(n)
            need += [i for i in n.all_input_nodes if i in computed]
    first_input, at = _first_user_input(specs, placeholders)
    constants = dict(ep.constants)
    new_specs: List[InputSpec] = []
    for i, n in enumerate(sorted(fold, key=lambda x: list(graph.nodes).index(x))):
        n.replace_all_uses_with(_constant_input(graph, first_input, f"folded_{i}", n, values[n], constants,
                                                new_specs))
    for n in reversed(list(graph.nodes)):
        if (n in computed or n.op == "get_attr") and not n.users:
            target = n.target if n.op == "get_attr" else None
            graph.erase_node(n)
            if target is not None and not any(m.op == "get_attr" and m.target == target for m in graph.nodes):
                delattr(gm, target)
    return _rebuild(ep, specs[:at] + new_specs + specs[at:], constants)


def _first_user_input(specs: List[InputSpec], placeholders: List[Node]):
    """The first user input's placeholder and its index among the input specs (new
    program constants go before it)."""
    at = next(i for i, s in enumerate(specs) if s.kind == InputKind.USER_INPUT)
    return placeholders[at], at


def _constant_input(graph: torch.fx.Graph, before: Node, name: str, like: Node, value: torch.Tensor,
                    constants: Dict, new_specs: List[InputSpec]) -> Node:
    """A new program constant ``name`` holding ``value`` (a copy), as a placeholder of
    ``graph`` inserted before ``before`` with ``like``'s metadata; its spec appended to
    ``new_specs``, its value put in ``constants``."""
    with graph.inserting_before(before):
        ph = graph.placeholder(name)
    ph.meta.update(like.meta)
    constants[name] = value.detach().clone()
    new_specs.append(InputSpec(kind=InputKind.CONSTANT_TENSOR, arg=TensorArgument(name=ph.name), target=name))
    return ph


def _evaluate(graph: torch.fx.Graph, values: Dict[Node, object], gm=None) -> Dict[Node, object]:
    """``values`` (the known inputs, by node) and every pure node of ``graph`` that reads
    only known values and literals, evaluated by its ATen kernel (``get_attr`` read from ``gm``)."""
    for node in graph.nodes:
        if node.op == "get_attr" and gm is not None:
            values[node] = getattr(gm, node.target)
        elif _pure(node) and all(i in values for i in node.all_input_nodes):
            args = torch.fx.node.map_arg(node.args, lambda a: values[a])
            kwargs = torch.fx.node.map_arg(node.kwargs, lambda a: values[a])
            with torch.no_grad():
                values[node] = node.target(*args, **kwargs)
    return values


def _known_inputs(ep: ExportedProgram, placeholders: List[Node]) -> Dict[Node, object]:
    """The values of the program's parameter, buffer and constant inputs, by placeholder."""
    values: Dict[Node, object] = {}
    for spec, node in zip(ep.graph_signature.input_specs, placeholders):
        if spec.kind in (InputKind.PARAMETER, InputKind.BUFFER):
            values[node] = ep.state_dict[spec.target] if spec.target in ep.state_dict else ep.constants[spec.target]
        elif spec.kind == InputKind.CONSTANT_TENSOR:
            values[node] = ep.constants[spec.target]
    return values


def fold_branches(ep: ExportedProgram) -> ExportedProgram:
    """``ep`` with the input-independent nodes of its ``torch.cond`` branches
    evaluated, as ``fold_constants`` does for the graph: a branch node that reads
    only operands the program knows (its parameters, buffers and constants) and
    literals is computed once, and its value becomes a constant of the program
    passed to the ``cond`` as one more operand (a branch may hold no tensor of
    its own: the program would not serialise); both branches take the new
    operand, the one that does not read it ignores it. Rewrites ``ep``'s graph
    in place: use only the returned program."""
    gm = ep.graph_module
    graph = gm.graph
    specs = list(ep.graph_signature.input_specs)
    placeholders = [n for n in graph.nodes if n.op == "placeholder"]
    known = _known_inputs(ep, placeholders)
    first_input, at = _first_user_input(specs, placeholders)
    constants = dict(ep.constants)
    new_specs: List[InputSpec] = []
    conds = [n for n in graph.nodes if n.op == "call_function" and n.target is torch.ops.higher_order.cond]
    for cond in conds:
        pred, true_attr, false_attr, operands = cond.args
        branches = [getattr(gm, true_attr.target), getattr(gm, false_attr.target)]
        added: List[Node] = []
        for b, branch in enumerate(branches):
            bgraph = branch.graph
            bph = [n for n in bgraph.nodes if n.op == "placeholder"]
            values = _evaluate(bgraph, {p: known[o] for p, o in zip(bph, operands) if o in known})
            fold = [n for n in bgraph.nodes if n in values and n.op == "call_function"
                    and isinstance(values[n], torch.Tensor) and values[n].is_contiguous()
                    and not any(u.op == "output" for u in n.users)
                    and any(u not in values for u in n.users)]
            for n in fold:
                name = f"folded_branch_{len(new_specs)}"
                added.append(_constant_input(graph, first_input, name, n, values[n], constants, new_specs))
                for other, br in enumerate(branches):  # one more operand for both branches, in order
                    last = [m for m in br.graph.nodes if m.op == "placeholder"][-1]
                    with br.graph.inserting_after(last):
                        bp = br.graph.placeholder(name)
                    bp.meta.update(n.meta)
                    if other == b:
                        n.replace_all_uses_with(bp)
            for n in reversed(list(bgraph.nodes)):
                if n in values and n.op == "call_function" and not n.users:
                    bgraph.erase_node(n)
        if added:
            cond.args = (pred, true_attr, false_attr, tuple(operands) + tuple(added))
    _recompile_branches(ep)
    return _rebuild(ep, specs[:at] + new_specs + specs[at:], constants)


def _graphs(ep: ExportedProgram) -> List[torch.fx.Graph]:
    """The program's graph and the graphs of its ``torch.cond`` branches."""
    gm = ep.graph_module
    return [gm.graph] + [getattr(gm, n.args[i].target).graph for n in gm.graph.nodes
                         if n.op == "call_function" and n.target is torch.ops.higher_order.cond for i in (1, 2)]


def drop_noops(ep: ExportedProgram) -> ExportedProgram:
    """``ep`` without nodes that return their input or only check metadata
    (see the module doc), in the graph and in its branches. Rewrites ``ep``'s
    graph in place."""
    for graph in _graphs(ep):
        for n in list(graph.nodes):
            if n.op != "call_function":
                continue
            if n.target is _aten._assert_tensor_metadata.default and not n.users:
                graph.erase_node(n)
                continue
            src = n.args[0] if n.args else None
            if not isinstance(src, Node) or any(u.op == "output" for u in n.users):
                continue
            same = n.target is _aten.alias.default
            if n.target is _aten.to.dtype and len(n.args) == 2 and not n.kwargs:
                same = isinstance(src.meta.get("val"), torch.Tensor) and src.meta["val"].dtype == n.args[1]
            if same:
                n.replace_all_uses_with(src)
                graph.erase_node(n)
    _recompile_branches(ep)
    return _rebuild(ep, list(ep.graph_signature.input_specs), dict(ep.constants))


def _recompile_branches(ep: ExportedProgram) -> None:
    for graph in _graphs(ep)[1:]:
        graph.lint()
        graph.owning_module.recompile()


def _key(node: Node):
    def norm(a):
        if isinstance(a, Node):
            return ("node", a.name)
        if isinstance(a, (list, tuple)):
            return (type(a).__name__,) + tuple(norm(x) for x in a)
        if isinstance(a, dict):
            return ("dict",) + tuple(sorted((k, norm(v)) for k, v in a.items()))
        return (type(a).__name__, repr(a))
    return node.target, norm(node.args), norm(node.kwargs)


def merge_duplicates(ep: ExportedProgram) -> ExportedProgram:
    """``ep`` with each repeated pure node (the same operator on the same
    arguments, e.g. one ``unsqueeze`` written twice) computed once. Only in a
    graph without in-place operations (where two equal views are the same
    value). Rewrites ``ep``'s graph in place."""
    graphs = _graphs(ep)
    mutating = [n for g in graphs for n in g.nodes if n.op == "call_function"
                and isinstance(n.target, torch._ops.OpOverload) and n.target._schema.is_mutable]
    if mutating:
        return ep
    for graph in graphs:
        seen: Dict = {}
        for n in list(graph.nodes):
            if not _pure(n):  # higher-order operators (torch.cond) are not pure here
                continue
            key = _key(n)
            if key in seen:
                n.replace_all_uses_with(seen[key])
                graph.erase_node(n)
            else:
                seen[key] = n
    _recompile_branches(ep)
    return _rebuild(ep, list(ep.graph_signature.input_specs), dict(ep.constants))


def _nonzero_count(node) -> bool:
    return (isinstance(node, Node) and node.target is _aten.sym_size.int and node.args[1] == 0
            and isinstance(node.args[0], Node) and node.args[0].target is _aten.nonzero.default)


def drop_nonzero_bounds(ep: ExportedProgram) -> ExportedProgram:
    """``ep`` without the runtime assertions ``0 <= u <= N`` on the number of
    rows ``u`` of a ``nonzero`` (torch.export bounds each data-dependent size;
    ``N`` is its input's largest element count under the input constraints,
    which the program's input checks enforce, so they cannot fail). Rewrites
    ``ep``'s graph in place."""
    graph = ep.graph_module.graph
    for n in list(graph.nodes):
        if n.op != "call_function" or n.target is not _aten._assert_scalar.default:
            continue
        cmp = n.args[0]
        if (isinstance(cmp, Node) and cmp.op == "call_function" and cmp.target in (operator.ge, operator.le)
                and _nonzero_count(cmp.args[0]) and isinstance(cmp.args[1], int)
                and (cmp.target is operator.le or cmp.args[1] <= 0)):
            graph.erase_node(n)
            if not cmp.users:
                graph.erase_node(cmp)
    for n in list(graph.nodes):  # the sizes nothing reads any more
        if _nonzero_count(n) and not n.users:
            graph.erase_node(n)
    return _rebuild(ep, list(ep.graph_signature.input_specs), dict(ep.constants))


def optimise(ep: ExportedProgram) -> ExportedProgram:
    """Every pass of this module; values unchanged."""
    return merge_duplicates(fold_branches(fold_constants(drop_nonzero_bounds(drop_noops(ep)))))


def direct_module(ep: ExportedProgram) -> torch.fx.GraphModule:
    """``ep.module()`` with each ATen ``OpOverload`` call bound to the operator's
    dispatcher entry (see the module doc): same kernels, same order, same values,
    less Python per node, in the graph and in its ``torch.cond`` branches (which
    ``ep.module()`` shares with ``ep``: they are copied first, so ``ep`` keeps its
    own). Input-constraint hooks and every other node are kept."""
    gm = ep.module()
    for node in gm.graph.nodes:
        if node.op == "call_function" and node.target is torch.ops.higher_order.cond:
            for branch in node.args[1:3]:
                setattr(gm, branch.target, copy.deepcopy(getattr(gm, branch.target)))
    for module in [m for m in gm.modules() if isinstance(m, torch.fx.GraphModule)]:
        for node in module.graph.nodes:
            t = node.target
            if node.op == "call_function" and isinstance(t, torch._ops.OpOverload):
                direct = functools.partial(t._op)
                # a name and a module outside ``torch`` make FX emit a global for it
                # (a ``torch.*`` module would be printed as ``torch.ops.<name>``)
                direct.__name__ = str(t).replace(".", "_")
                direct.__module__ = "sigp_torch.direct_aten"
                node.target = direct
        module.recompile()
    return gm


def node_count(ep: ExportedProgram) -> int:
    """Operator calls the program's graph runs (its ``call_function`` nodes, branches excluded)."""
    return sum(1 for n in ep.graph.nodes if n.op == "call_function")
