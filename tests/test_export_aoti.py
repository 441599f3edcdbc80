"""``sigp export --format aoti``: the planner compiled by AOTInductor equals
``SIGPPlanner.plan`` (the same bases; velocity, mean, score and risk within the
parity tolerance) on random scenes, and loads through ``export.load``.
Compiling takes 1-2 minutes (once for the module); skipped where no C++
compiler is on PATH."""
import pytest
import torch

from sigp_torch import export as E
from sigp_torch import export_aoti as A
from sigp_torch.scenes import demo_scene
from test_export import trained_like  # parameters moved off their defaults

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def planner():
    return trained_like()


@pytest.fixture(scope="module")
def package(tmp_path_factory, planner):
    missing = A.compiler_missing()
    if missing is not None:
        pytest.skip(missing)
    path = str(tmp_path_factory.mktemp("aoti") / "planner_aoti.pt2")
    E.save(planner, path, "aoti")
    return path


def test_aoti_parity_random_scenes(planner, package):
    assert A.is_package(package)
    runner = E.load(package)
    res = E.parity(planner, runner, scenes=40, seed=21, max_n=40, fixed_history=True)
    assert res["ok"], res["mismatches"]
    rh, rg, ph, pm = demo_scene()
    for n in (0, 1):  # sizes 0 and 1 are not specialised away
        ref = planner.plan(rh, rg, ph[:n], pm[:n])
        vel, _, l_idx, k_idx, score, *_ = runner(rh, rg, ph[:n], pm[:n])
        assert int(l_idx) == int(ref.robot_basis) and k_idx.shape == (n,)
        assert torch.allclose(vel, ref.velocity, rtol=1e-5, atol=1e-6)
        assert torch.allclose(score, ref.score, rtol=1e-5, atol=1e-6)


def test_aoti_is_not_a_torch_export_program(package, tmp_path):
    assert not A.is_package(str(tmp_path / "missing.pt2"))
    torch.save({"x": 1}, str(tmp_path / "other.pt"))
    assert not A.is_package(str(tmp_path / "other.pt"))


def test_aoti_refuses_sampled_selection(planner, tmp_path):
    with pytest.raises(E.ExportError, match="--format aoti"):
        E.compile_package(planner.replace(selection="sampled"), str(tmp_path / "x.pt2"))
