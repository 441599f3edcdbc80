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


def test_aoti_runner_refuses_bad_input_in_one_line(planner, package):
    """The package describes its inputs (``export_inputs``) and ``export.load`` checks
    them before the compiled code reads them: a float mask or float64 positions,
    which the compiled code would misread until the plan's final check ends the
    process, are refused with the argument's name; good input plans as the bare
    runner does, bit for bit."""
    from sigp_torch import export_inputs as I

    runner = E.load(package)
    assert isinstance(runner, I.CheckedRunner) and I.METADATA_KEY in runner.get_metadata()
    bare = A.load_package(package)
    rh, rg, ph, pm = demo_scene()
    for a, b in zip(runner(rh, rg, ph, pm), bare(rh, rg, ph, pm)):
        assert torch.equal(a, b)
    cases = [((rh, rg, ph, pm.float()), ValueError,
              "peds_mask: expected a bool tensor (True = observed), got dtype torch.float32"),
             ((rh.double(), rg, ph, pm), ValueError,
              "robot_history: expected dtype torch.float32 (the package's), got torch.float64"),
             ((rh, rg, ph), TypeError,
              "the planner program takes 4 inputs (robot_history, robot_goal, peds_history, peds_mask), got 3"),
             ((rh, rg, ph[:, :4], pm[:, :4]), ValueError,
              "peds_history: expected shape (n, m, 2) with m >= 8 (the program's bound), got (3, 4, 2)")]
    cases.append(((rh, rg.long(), ph, pm), ValueError,
                  "robot_goal: expected dtype torch.float32 (the package's), got torch.int64"))
    # a non-contiguous input (same values) plans as the contiguous one: the runner copies it
    ph_t = ph.transpose(0, 1).contiguous().transpose(0, 1)
    assert not ph_t.is_contiguous()
    for a, b in zip(runner(rh, rg, ph_t, pm), bare(rh, rg, ph, pm)):
        assert torch.equal(a, b)
    for args, kind, message in cases:
        with pytest.raises(kind) as err:
            runner(*args)
        assert str(err.value) == message
