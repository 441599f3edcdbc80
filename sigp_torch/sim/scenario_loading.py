"""Scenario files: YAML loading, typed coercion of mappings into the scenario
dataclasses, dotted-key overrides (:mod:`.scenarios` re-exports every public
name here).

The kinds and built-ins are those of :mod:`.scenario_registry`, which this
module sits on top of.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any, Optional, Union

from .scenario_base import Scenario
from .scenario_registry import BUILTIN_SCENARIOS, SCENARIO_KINDS

__all__ = [
    "scenario_dir",
    "scenario_names",
    "load_scenario",
    "scenario_from_dict",
    "apply_overrides",
]


def scenario_dir() -> Optional[Path]:
    """``$SIGP_SCENARIO_DIR`` or the repository's ``configs/scenarios``."""
    env = os.environ.get("SIGP_SCENARIO_DIR")
    if env:
        return Path(env)
    from ..resources import bundled

    try:
        return bundled("configs", "scenarios")
    except FileNotFoundError:
        return None


def scenario_names() -> list[str]:
    names = set(BUILTIN_SCENARIOS)
    d = scenario_dir()
    if d is not None:
        names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def _coerce(value: Any, tp: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is Union or (hasattr(types, "UnionType") and isinstance(tp, types.UnionType)):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _coerce(value, inner[0], key, source)
        raise TypeError(f"unsupported type {tp}")  # pragma: no cover
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ValueError(f"{source}: '{key}' must be a mapping, got {value!r}")
        return _build(tp, value, source, prefix=key + ".")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{source}: '{key}' must be a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not (
            isinstance(value, int) or (isinstance(value, float) and value.is_integer())
        ):
            raise ValueError(f"{source}: '{key}' must be an integer, got {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    if origin is tuple:
        if isinstance(value, str) or not isinstance(value, (list, tuple)):
            raise ValueError(f"{source}: '{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{source}: '{key}' must have {len(args)} entries, got {value!r}")
        return tuple(_coerce(v, a, f"{key}[{i}]", source) for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{source}: '{key}' must be a mapping, got {value!r}")
        kt, vt = args
        return {
            _coerce(k, kt, f"{key} key", source): _coerce(v, vt, f"{key}.{k}", source)
            for k, v in value.items()
        }
    raise TypeError(f"unsupported field type {_type_name(tp)} for '{key}'")  # pragma: no cover


def _build(cls: type, data: dict[str, Any], source: str, prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            raise ValueError(
                f"{source}: unknown key '{prefix}{key}' for {cls.__name__} "
                f"(valid keys: {', '.join(sorted(fields))})"
            )
        kwargs[key] = _coerce(value, hints[key], prefix + key, source)
    return cls(**kwargs)


def scenario_from_dict(data: dict[str, Any], *, name: str = "", source: str = "<dict>") -> "Scenario":
    """Build a scenario from a mapping with a ``kind`` key (and the kind's fields)."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: a scenario must be a mapping, got {type(data).__name__}")
    data = dict(data)
    kinds = SCENARIO_KINDS
    kind = data.pop("kind", None)
    if kind is None:
        raise ValueError(f"{source}: missing key 'kind' (one of: {', '.join(kinds)})")
    if kind not in kinds:
        raise ValueError(f"{source}: unknown kind {kind!r} (valid: {', '.join(kinds)})")
    data.setdefault("name", name or kind)
    scenario = _build(kinds[kind], data, source)
    scenario.validate()
    return scenario


def _set_nested(data: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    cur = data
    for p in parts[:-1]:
        nxt = cur.get(p)
        if nxt is None:
            nxt = {}
            cur[p] = nxt
        if not isinstance(nxt, dict):
            raise ValueError(f"override '{dotted}': '{p}' is not a mapping")
        cur = nxt
    cur[parts[-1]] = value


def apply_overrides(data: dict[str, Any], overrides: Optional[dict[str, Any]]) -> dict[str, Any]:
    """Return a copy of the raw scenario mapping with dotted-key overrides set
    (``{"robot.max_speed": 1.2, "num_humans": 10}``)."""
    import copy

    out = copy.deepcopy(data)
    for k, v in (overrides or {}).items():
        _set_nested(out, k, v)
    return out


def _read_yaml(path: Path) -> dict[str, Any]:
    import yaml

    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a scenario file must hold a mapping")
    return data


def load_scenario(name_or_path: Union[str, os.PathLike], overrides: Optional[dict[str, Any]] = None) -> "Scenario":
    """Load a scenario by name (``configs/scenarios/NAME.yaml`` or a built-in)
    or from a YAML path, then apply dotted-key ``overrides``."""
    text = str(name_or_path)
    path: Optional[Path] = None
    if text.endswith((".yaml", ".yml")) or os.sep in text:
        path = Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"scenario file not found: {path}")
    else:
        d = scenario_dir()
        if d is not None and (d / f"{text}.yaml").is_file():
            path = d / f"{text}.yaml"
        elif text not in BUILTIN_SCENARIOS:
            raise ValueError(f"unknown scenario {text!r}; valid: {', '.join(scenario_names())}")
    if path is not None:
        data, source, name = _read_yaml(path), str(path), path.stem
    else:
        data, source, name = BUILTIN_SCENARIOS[text], f"<builtin {text}>", text
    return scenario_from_dict(apply_overrides(data, overrides), name=name, source=source)
