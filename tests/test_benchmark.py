"""``sigp benchmark``'s sparsity ratios: structure and consistency (never timing).

The plan-over-dense ratio of each exported format must come from the same
scenes and the same run as the dense pass and the eager plan, the formats
alternating call by call; these tests check what was called, in which order,
on which inputs, and that every ratio is the quotient of the times it reports.
"""
import math

import pytest
import torch

from sigp_torch import benchmark
from sigp_torch.config import SIGPConfig
from sigp_torch.planner import SIGPPlanner

SMALL = dict(n=3, n_large=5, scenes=2, repeats=6)


@pytest.fixture(scope="module")
def planner() -> SIGPPlanner:
    return SIGPPlanner(SIGPConfig())


class Recorder:
    """A runner that records its calls (name, inputs) in a shared log and returns nothing."""

    def __init__(self, name: str, log: list) -> None:
        self.name = name
        self.log = log

    def __call__(self, *scene):
        self.log.append((self.name, [t.clone() for t in scene]))


def _recording_planner(planner: SIGPPlanner, log: list) -> SIGPPlanner:
    """``planner`` whose ``plan`` also logs its calls (as "eager")."""
    rec = planner.replace()
    inner = rec.plan

    def plan(*scene):
        log.append(("eager", [torch.as_tensor(t).clone() for t in scene]))
        return inner(*scene)

    rec.plan = plan
    return rec


def test_ratios_are_the_quotients_of_the_times(planner):
    log: list = []
    runners = {"eager": planner.plan, "scripted": Recorder("scripted", log), "aoti": Recorder("aoti", log)}
    res = benchmark.sparsity_ratios(planner, runners=runners, **SMALL)
    for key in ("n", "n_large", "plan_ms", "dense_pass_ms", "plan_over_dense_pass", "plan_large_ms",
                "large_over_small"):  # the keys of before
        assert key in res
    assert res["plan_over_dense_pass"] == pytest.approx(res["plan_ms"] / res["dense_pass_ms"], rel=1e-12)
    assert res["large_over_small"] == pytest.approx(res["plan_large_ms"] / res["plan_ms"], rel=1e-12)
    assert res["plan_over_dense_pass_cpu"] == pytest.approx(res["plan_cpu_ms"] / res["dense_pass_cpu_ms"], rel=1e-12)
    for name in benchmark.SPARSITY_FORMATS:
        ms = res[f"{name}_plan_ms"]
        assert ms > 0 and math.isfinite(ms)
        assert res[f"{name}_over_dense_pass"] == pytest.approx(ms / res["dense_pass_ms"], rel=1e-12)
        assert res[f"{name}_over_dense_pass_cpu"] == pytest.approx(res[f"{name}_plan_cpu_ms"]
                                                                   / res["dense_pass_cpu_ms"], rel=1e-12)
    assert res["runs"] == max(3, SMALL["repeats"] // SMALL["scenes"]) * SMALL["scenes"]


def test_formats_alternate_on_the_same_scenes(planner):
    log: list = []
    rec = _recording_planner(planner, log)
    runners = {"eager": rec.plan, "scripted": Recorder("scripted", log), "aoti": Recorder("aoti", log)}
    res = benchmark.sparsity_ratios(rec, runners=runners, **SMALL)
    small = [(name, sc) for name, sc in log if sc[2].shape[0] == SMALL["n"]]
    names = [name for name, _ in small]
    per_scene = 2 + res["runs"] // SMALL["scenes"]  # warm-up calls, then the timed ones
    assert names == ["eager", "scripted", "aoti"] * (per_scene * SMALL["scenes"])  # call by call
    # every format got exactly the inputs the eager plan got, call for call
    for i in range(0, len(small), 3):
        ref = small[i][1]
        for _, sc in small[i + 1:i + 3]:
            assert all(torch.equal(a, b) for a, b in zip(ref, sc))
    assert len({tuple(sc[2].reshape(-1).tolist()) for _, sc in small}) == SMALL["scenes"]
    # the large crowd: the eager plan only
    assert {name for name, sc in log if sc[2].shape[0] == SMALL["n_large"]} == {"eager"}


def test_without_runners_only_the_eager_plan(planner):
    res = benchmark.sparsity_ratios(planner, **SMALL)
    assert not any(k.startswith(f) for k in res for f in benchmark.SPARSITY_FORMATS)


def test_a_format_that_failed_names_its_reason(planner):
    log: list = []
    built = {"aoti_ms": None, "aoti_error": "no compiler here"}
    res = benchmark.sparsity_ratios(planner, runners={"eager": planner.plan, "scripted": Recorder("s", log)},
                                    built=built, **SMALL)
    assert res["aoti_plan_ms"] is None and res["aoti_error"] == "no compiler here"
    assert res["scripted_plan_ms"] > 0
    text = benchmark.markdown({"rows": [], "profile": {"n": 3, "stages_ms": {}}, "sparsity": res})
    assert "Sparsity, scripted: plan at n=3" in text and "Sparsity, aoti: not measured (no compiler here)" in text
    assert "Sparsity in thread CPU time" in text


def test_real_torchscript_runner_shared_with_export_latency(planner, tmp_path):
    """The scripted module built once by ``export_runners`` times in both reports."""
    info: dict = {}
    runners = benchmark.export_runners(planner, False, str(tmp_path), info)
    assert {"eager", "scripted"} <= set(runners) and "aoti" not in runners
    sp = benchmark.sparsity_ratios(planner, runners=runners, built=info, **SMALL)
    assert sp["scripted_plan_ms"] > 0 and "aoti_plan_ms" not in sp
    lat = benchmark.export_latency(planner, n=3, scenes=1, repeats=3, runners=runners, built=info)
    assert lat["scripted_ms"] > 0 and lat["eager_ms"] > 0
    assert ("exported_ms" in lat) == ("exported" in runners)
