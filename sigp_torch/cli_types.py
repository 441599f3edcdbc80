"""argparse value types shared by the ``sigp`` subcommands (a bad value is argparse's one-line
usage error, exit code 2) and the ``KEY=VALUE`` option parser."""
import argparse
from typing import Any, Dict, Optional, Sequence

__all__ = ["config_overrides", "planner_changes", "parse_kv", "positive_int", "tuplify", "SIGP_HELP"]


def positive_int(text: str) -> int:
    """An integer >= 1 (``--workers``, ``--repeats``, ``--threads``, ``--episodes``, ...)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def parse_kv(items: Optional[Sequence[str]], what: str) -> Dict[str, Any]:
    """``KEY=VALUE`` items (``--set``, ``--sigp``) as a dict, each value read as YAML; ``what`` names
    the option in the error."""
    import yaml

    out: Dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{what} expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def tuplify(x: Any) -> Any:
    """YAML lists as (nested) tuples, the form ``SIGPConfig`` fields take."""
    if isinstance(x, list):
        return tuple(tuplify(v) for v in x)
    return x


#: The ``--sigp`` option's help (``sigp plan``, ``sigp export``).
SIGP_HELP = ("SIGPConfig override (YAML value), repeatable, e.g. --sigp ped_noise_scale=0.05 (your tracker's "
             "noise); a field that sets a learned value replaces it")


def config_overrides(items: Optional[Sequence[str]]) -> Dict[str, Any]:
    """``--sigp KEY=VALUE`` items as ``SIGPConfig`` changes (YAML lists as tuples); an
    unknown field is a one-line error naming it (the values are checked by ``SIGPConfig``)."""
    import dataclasses

    from .config import SIGPConfig

    changes = {k: tuplify(v) for k, v in parse_kv(items, "--sigp").items()}
    known = {f.name for f in dataclasses.fields(SIGPConfig)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(f"--sigp: unknown SIGPConfig field(s) {unknown}; valid: {', '.join(sorted(known))}")
    return changes


def planner_changes(args: argparse.Namespace) -> Dict[str, Any]:
    """The ``SIGPConfig`` changes of ``sigp plan`` / ``sigp export``: ``--sigp`` items
    (``config_overrides``), then ``--overlap``, ``--selection``, ``--pointwise-method``
    where given (those flags win over a ``--sigp`` of the same field)."""
    changes = config_overrides(getattr(args, "sigp", None))
    changes.update({k: getattr(args, k) for k in ("overlap", "selection", "pointwise_method") if getattr(args, k, None)})
    return changes
