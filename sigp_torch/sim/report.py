"""Output of ``sigp simulate``: the markdown table and the ``results.json`` payload."""

from __future__ import annotations

import math
from typing import Any, Optional

__all__ = ["format_table", "results_json"]


def _iv(v: Any) -> tuple[float, float, float]:
    if isinstance(v, dict):
        return v.get("value", math.nan), v.get("low", math.nan), v.get("high", math.nan)
    if hasattr(v, "value"):
        return v.value, v.low, v.high
    return (math.nan if v is None else float(v)), math.nan, math.nan


def _fmt(v: Any, digits: int = 2, ci: bool = True) -> str:
    val, low, high = _iv(v)
    if val is None or not math.isfinite(val):
        return "-"
    s = f"{val:.{digits}f}"
    if ci and low is not None and high is not None and math.isfinite(low) and math.isfinite(high):
        s += f" [{low:.{digits}f}, {high:.{digits}f}]"
    return s


def format_table(summary: dict[str, dict[str, Any]]) -> str:
    """Markdown table, one row per planner (95 % intervals in brackets; ``-``
    marks a metric without data, e.g. a path ratio outside replay).

    Columns beyond the CrowdNav ones: ``unwinnable`` (episodes every planner
    must lose, counted in the overall rates), success / collision over the
    winnable episodes, ``blindsided`` (replay: collisions with a person whose
    track began within reach less than a second before, see
    :func:`.unwinnable.check_blindside`) and the collisions that were neither
    (over all episodes), the path length ratio to the replaced person's own path
    (mean over successes) and the share of those above 1.25, and the shares of
    episodes with a centre distance below 0.21 m and 0.3 m.
    """
    from .metrics import CONTACT_DISTS, PATH_RATIO_THRESHOLD, contact_key

    ratio_key = f"path_ratio_over_{PATH_RATIO_THRESHOLD:g}"
    head = [
        "planner", "episodes", "success", "collision", "timeout", "errors", "unwinnable",
        "success (winnable)", "collision (winnable)", "blindsided", "collision (foreseeable)", "nav time (s)", "min gap (m)", "discomfort",
        "path (m)", "path ratio", f"ratio > {PATH_RATIO_THRESHOLD:g}",
        *(f"contact < {d:g} m" for d in CONTACT_DISTS), "freezing", "plan ms (median / p95)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for p, s in summary.items():
        pm, p95 = s.get("plan_time_median", math.nan), s.get("plan_time_p95", math.nan)
        plan = "-" if pm is None or not math.isfinite(pm) else f"{pm * 1e3:.1f} / {p95 * 1e3:.1f}"
        row = [
            p,
            str(s["episodes"]),
            _fmt(s["success"]),
            _fmt(s["collision"]),
            _fmt(s["timeout"]),
            str(s.get("error_count", 0)),
            str(s.get("unwinnable_count", 0)),
            _fmt(s.get("success_winnable")),
            _fmt(s.get("collision_winnable")),
            str(s.get("blindsided_count", 0)),
            _fmt(s.get("collision_foreseeable")),
            _fmt(s["nav_time"]),
            _fmt(s["min_gap"]),
            _fmt(s["discomfort"]),
            _fmt(s["path_length"], ci=False),
            _fmt(s.get("path_ratio")),
            _fmt(s.get(ratio_key)),
            *(_fmt(s.get(contact_key(d))) for d in CONTACT_DISTS),
            _fmt(s["freezing"]),
            plan,
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, numpy -> Python, dataclasses -> dicts."""
    import numpy as np

    if hasattr(x, "to_dict"):
        x = x.to_dict()
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def results_json(scenario, results, summary, *, seed: int, visible: Optional[bool], elapsed: float) -> dict:
    """JSON-safe results. Replay runs add ``human`` (the replaced people's
    own walks: summary and per-episode metrics) beside ``planners``."""
    import dataclasses

    from .harness import HUMAN_ROW, human_results

    out = {
        "scenario": {"kind": scenario.kind, **dataclasses.asdict(scenario)},
        "seed": seed,
        "visible": scenario.visible if visible is None else visible,
        "elapsed_s": elapsed,
        "planners": {
            p: {"summary": summary[p], "episodes": [r.summary() for r in rs]} for p, rs in results.items()
        },
    }
    humans = human_results(results)
    if humans and HUMAN_ROW in summary and HUMAN_ROW not in results:
        out["human"] = {
            "summary": summary[HUMAN_ROW],
            "episodes": [{"index": i, **m.to_dict()} for i, m in humans],
        }
    return _clean(out)
