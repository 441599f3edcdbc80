"""Input checks of a loaded ``torch.export`` planner program: one line each, naming the argument.

A program's own checks speak torch's language: a wrong number of inputs gives
a dozen lines about pytree specs, a float mask fails inside the graph with an
FX traceback, a numpy array with ``'int' object is not callable``, a short
history with ``Guard failed: peds_history.size()[1] >= 8``. ``export.load``
puts ``check_hook`` in front of them (a forward pre-hook, run first): it reads
what the program accepts from the program itself (its user inputs' ranks,
static sizes, dtypes and the ranges of its dynamic sizes, ``input_specs``) and
refuses anything else with a ``TypeError`` (count, type) or ``ValueError``
(shape, dtype) that names the argument, in the words of ``validate``. Only
metadata is read (no tensor is computed): the values' checks (finiteness)
stay in the graph. Programs whose inputs are not the planner's
(``PROGRAM_INPUTS``, in order) get no hook.

AOTInductor packages compiled by ``export.compile_package`` carry the same
description in their metadata (``METADATA_KEY``), and ``export.load`` wraps
their runner in ``CheckedRunner``: there the check matters more, because the
compiled code reads each input as the dtype it was compiled for, and a float
mask or float64 positions end the process (a C++ ``std::terminate`` from the
plan's final check) instead of raising; the dtype must then be exact.
"""
import json
from typing import Dict, List, NamedTuple, Optional, Tuple, Union

import torch
from torch.export import ExportedProgram
from torch.export.graph_signature import InputKind

from .validate import _real, _shape_str

#: The planner program's inputs, in order (the fifth only in programs exported with ``peds_radius``).
PROGRAM_INPUTS = ("robot_history", "robot_goal", "peds_history", "peds_mask", "peds_radius")
#: The letters of their dimensions, as the docs write the shapes.
DIM_NAMES = {"robot_history": ("m_r", "2"), "robot_goal": ("2",), "peds_history": ("n", "m", "2"),
             "peds_mask": ("n", "m"), "peds_radius": ("n",)}

Dim = Union[int, Tuple[str, int, int]]  # a static size, or (symbol, lowest, highest)


class ProgramInput(NamedTuple):
    """What the program accepts for one input: its name, whether it is a bool
    tensor (else real numbers) and its dimensions."""

    name: str
    is_bool: bool
    dims: List[Dim]
    dtype: str = ""  # the compiled dtype, e.g. "torch.float32"


def program_inputs(ep: ExportedProgram) -> Optional[List[ProgramInput]]:
    """The user inputs of ``ep`` as ``ProgramInput``s, or None when they are not
    the planner's (``PROGRAM_INPUTS``, in order)."""
    nodes = [n for n in ep.graph.nodes if n.op == "placeholder"]
    users = [n for s, n in zip(ep.graph_signature.input_specs, nodes) if s.kind == InputKind.USER_INPUT]
    if tuple(n.name for n in users) != PROGRAM_INPUTS[:len(users)] or len(users) < 4:
        return None
    ranges = {str(k): v for k, v in ep.range_constraints.items()}
    out = []
    for node in users:
        val = node.meta.get("val")
        if not isinstance(val, torch.Tensor):
            return None
        dims: List[Dim] = []
        for d in val.shape:
            if isinstance(d, torch.SymInt):
                sym = str(d.node.expr)
                vr = ranges.get(sym)
                lo = int(vr.lower) if vr is not None else 0
                hi = int(vr.upper) if vr is not None and vr.upper.is_finite else 2 ** 62
                dims.append((sym, lo, hi))
            else:
                dims.append(int(d))
        out.append(ProgramInput(node.name, val.dtype == torch.bool, dims, str(val.dtype)))
    return out


def _shape(t: torch.Tensor) -> str:
    return _shape_str(list(t.shape))


def _want(spec: ProgramInput) -> str:
    """The shape the docs write for ``spec``, in letters (``validate``'s layout)."""
    letters = DIM_NAMES.get(spec.name, tuple(f"d{i}" for i in range(len(spec.dims))))
    return "(" + ", ".join(letters) + ("," if len(letters) == 1 else "") + ")"


def check_inputs(specs: List[ProgramInput], args: tuple, kwargs: Dict, exact_dtype: bool = False) -> None:
    """Refuse, in one line naming the argument, inputs the program would not
    take (see the module doc); ``args``/``kwargs`` as the module is called (the
    program takes positional inputs only). ``exact_dtype``: each input must have
    the dtype it was compiled for (an AOTInductor package; a ``torch.export``
    program converts other real dtypes itself, as the eager planner does)."""
    names = [s.name for s in specs]
    if kwargs:
        raise TypeError(f"the planner program takes its inputs by position ({', '.join(names)}), "
                        f"got the keyword {next(iter(kwargs))!r}")
    given = list(args)
    if len(given) != len(specs):
        raise TypeError(f"the planner program takes {len(specs)} inputs ({', '.join(names)}), got {len(given)}"
                        + (" (this program has no peds_radius input: export it with --peds-radius)"
                           if len(given) == 5 and len(specs) == 4 else ""))
    seen: Dict[str, Tuple[int, str]] = {}
    for spec, x in zip(specs, given):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{spec.name}: expected a torch.Tensor, got {type(x).__name__}")
        if spec.is_bool and x.dtype != torch.bool:
            raise ValueError(f"{spec.name}: expected a bool tensor (True = observed), got dtype {x.dtype}")
        if not spec.is_bool:
            _real(x, spec.name, x.dtype)  # bool or complex positions: validate's message
        if exact_dtype and spec.dtype and str(x.dtype) != spec.dtype:
            raise ValueError(f"{spec.name}: expected dtype {spec.dtype} (the package's), got {x.dtype}")
        if x.dim() != len(spec.dims):
            raise ValueError(f"{spec.name}: expected shape {_want(spec)}, got {_shape(x)}")
        letters = DIM_NAMES.get(spec.name, ())
        for i, d in enumerate(spec.dims):
            size = int(x.shape[i])
            letter = letters[i] if i < len(letters) else f"dim {i}"
            if isinstance(d, int):
                if size != d:
                    raise ValueError(f"{spec.name}: expected shape {_want(spec)}, got {_shape(x)}")
                continue
            sym, lo, hi = d
            if size < lo or size > hi:
                bound = f"{letter} >= {lo}" if size < lo else f"{letter} <= {hi}"
                raise ValueError(f"{spec.name}: expected shape {_want(spec)} with {bound} (the program's bound), "
                                 f"got {_shape(x)}")
            if sym in seen and seen[sym][0] != size:
                first, where = seen[sym]
                raise ValueError(f"{spec.name}: {letter} = {size} does not match {where}'s {first}; "
                                 f"expected shape {_want(spec)} matching it, got {_shape(x)}")
            seen.setdefault(sym, (size, spec.name))


def check_hook(ep: ExportedProgram):
    """The forward pre-hook for ``ep``'s module (None for a program that is not a planner's)."""
    specs = program_inputs(ep)
    if specs is None:
        return None

    def hook(module, args, kwargs):
        check_inputs(specs, args, kwargs)
        return None
    return hook


def guard(module: torch.nn.Module, ep: ExportedProgram) -> torch.nn.Module:
    """``module`` (``ep``'s, e.g. ``export_passes.direct_module(ep)``) with ``check_hook``
    run before its own input checks; returned as is for a program that is not a planner's."""
    hook = check_hook(ep)
    if hook is not None:
        module.register_forward_pre_hook(hook, prepend=True, with_kwargs=True)
    return module


# ------------------------------------------------------- AOTInductor packages
#: The package metadata key holding the inputs' description (``spec_json``).
METADATA_KEY = "sigp_inputs"


def spec_json(specs: List[ProgramInput]) -> str:
    """``specs`` as JSON, for an AOTInductor package's metadata (``METADATA_KEY``)."""
    return json.dumps([{"name": s.name, "bool": s.is_bool, "dtype": s.dtype,
                        "dims": [d if isinstance(d, int) else list(d) for d in s.dims]} for s in specs])


def package_metadata(ep: ExportedProgram) -> Dict[str, str]:
    """The AOTInductor package metadata describing ``ep``'s inputs (empty for a program
    that is not a planner's)."""
    specs = program_inputs(ep)
    return {} if specs is None else {METADATA_KEY: spec_json(specs)}


def specs_from_json(text: str) -> List[ProgramInput]:
    """``spec_json``'s inverse."""
    return [ProgramInput(str(e["name"]), bool(e["bool"]),
                         [int(d) if isinstance(d, int) else (str(d[0]), int(d[1]), int(d[2])) for d in e["dims"]],
                         str(e.get("dtype", "")))
            for e in json.loads(text)]


class CheckedRunner:
    """An AOTInductor package's runner with ``check_inputs`` in front: its compiled
    code reads each input's memory as the dtype it was compiled for (a float
    mask read as bools, float64 positions as float32: the plan's own final
    check then ends the process), so bad input must be refused before. Every
    other attribute is the runner's."""

    def __init__(self, runner, specs: List[ProgramInput]) -> None:
        self.runner = runner
        self.specs = specs

    def __call__(self, *args, **kwargs):
        check_inputs(self.specs, args, kwargs, exact_dtype=True)
        # the compiled code assumes contiguous strides (torch checks them only under
        # AOTI_RUNTIME_CHECK_INPUTS=1): a copy where a tensor is not, the same values
        return self.runner(*[a.contiguous() for a in args])

    def __getattr__(self, name: str):
        return getattr(self.runner, name)


def guard_runner(runner):
    """``runner`` (``torch._inductor.aoti_load_package``'s) as a ``CheckedRunner`` when its
    package describes its inputs (compiled by ``export.compile_package``), else as is."""
    text = runner.get_metadata().get(METADATA_KEY) if hasattr(runner, "get_metadata") else None
    return runner if text is None else CheckedRunner(runner, specs_from_json(text))
