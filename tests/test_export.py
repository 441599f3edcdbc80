"""``sigp export``: the scripted (TorchScript) and ``torch.export`` planners
against ``SIGPPlanner.plan`` (parity on random scenes), their input checks,
self-containment (a fresh process that cannot import ``sigp_torch``) and the
C++ loader in ``tests/cpp`` (marker ``cpp``)."""
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import export as E
from sigp_torch.cli import main as sigp_main  # sigp export (python -m sigp_torch.export runs it)
from sigp_torch.bases import HeuristicProposer
from sigp_torch.numerics import cholesky_jitter
from sigp_torch.overlap import noncollision_table
from sigp_torch.scenes import demo_scene

CPP_DIR = Path(__file__).resolve().parent / "cpp"


def trained_like(config: SIGPConfig = SIGPConfig(), seed: int = 3) -> SIGPPlanner:
    """A planner whose learned parameters are moved off their defaults, so that
    parity shows the exported module carries the trained values."""
    planner = SIGPPlanner(config)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in planner.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=gen, dtype=p.dtype))
    return planner


def assert_parity(res):
    assert res["ok"], f"{res['mismatching']}/{res['scenes']} scenes differ: {res['mismatches']}"


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Small ops on one thread (as deployed, and steady on a loaded machine)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def planner() -> SIGPPlanner:
    return trained_like()


@pytest.fixture(scope="module")
def scripted(planner):
    return E.export_torchscript(planner)


@pytest.fixture(scope="module")
def program(planner):
    """The ``torch.export`` program (about 10 s to trace: built once)."""
    return E.export_program(planner)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory, scripted, program):
    d = tmp_path_factory.mktemp("exported")
    torch.jit.save(scripted, str(d / "planner.pt"))
    torch.export.save(program, str(d / "planner.pt2"))
    return d


# ------------------------------------------------------------ TorchScript
def test_scripted_parity_random_scenes(planner, scripted):
    res = E.parity(planner, scripted, scenes=50, seed=11, max_n=40)
    assert_parity(res)


@pytest.mark.parametrize("changes, scenes, max_n", [
    ({"pointwise_method": "exact"}, 3, 6),
    ({"overlap": "paper-joint"}, 8, 20),
    ({"overlap": "small-radius"}, 8, 20),
    ({"selection": "sampled", "num_samples": 64}, 8, 20),
    ({"dtype": "float64"}, 6, 20),
    ({"overlap_substeps": 3, "interaction_weight": 1.0}, 6, 20),
    ({"escape_headings": 16, "risk_velocity_std": 0.15, "risk_margin": 0.15}, 6, 20),
])
def test_scripted_parity_modes(planner, changes, scenes, max_n):
    p = planner.replace(**changes)
    module = E.export_torchscript(p)
    assert module.overlap == p.config.overlap and module.selection == p.config.selection
    assert_parity(E.parity(p, module, scenes=scenes, seed=5, max_n=max_n))


def test_zero_and_one_pedestrians(planner, scripted):
    rh, rg, ph, pm = demo_scene()
    for peds, mask in ((ph[:0], pm[:0]), (torch.zeros(0), torch.zeros(0, dtype=torch.bool)), (ph[:1], pm[:1])):
        ref = planner.plan(rh, rg, peds, mask)
        vel, mean, l_idx, k_idx, score, feasible, risk = scripted(rh, rg, peds, mask)
        assert torch.equal(vel, ref.velocity) and torch.equal(score, ref.score)
        assert int(l_idx) == int(ref.robot_basis) and torch.equal(k_idx, ref.ped_bases)
    vel, *_ = scripted(rh, rg, ph)  # peds_mask defaults to all observed
    assert torch.equal(vel, planner.plan(rh, rg, ph).velocity)


def test_plan_batch_matches_eager(planner, scripted):
    gen = torch.Generator().manual_seed(2)
    scenes = [E.parity_scene(gen, n, m=8, m_r=4) for n in (0, 5, 12)]
    n_max = 12
    rh = torch.stack([s[0] for s in scenes])
    rg = torch.stack([s[1] for s in scenes])
    ph = torch.zeros(3, n_max, 8, 2)
    pm = torch.zeros(3, n_max, 8, dtype=torch.bool)
    am = torch.zeros(3, n_max, dtype=torch.bool)
    for b, s in enumerate(scenes):
        n = s[2].shape[0]
        ph[b, :n], pm[b, :n], am[b, :n] = s[2], s[3], True
    ph[0, 3] = float("nan")  # padding may hold anything
    ref = planner.plan_batch(rh, rg, ph, pm, am)
    vel, mean, l_idx, k_idx, score, feasible, risk = scripted.plan_batch(rh, rg, ph, pm, am)
    assert vel.shape == (3, 2) and mean.shape == (3, planner.config.horizon, 2) and k_idx.shape == (3, n_max)
    assert torch.equal(l_idx, ref.robot_basis) and torch.equal(k_idx, ref.ped_bases)
    assert torch.allclose(vel, ref.velocity, rtol=1e-5, atol=1e-6)
    assert torch.allclose(score, ref.score, rtol=1e-5, atol=1e-6)
    for b, s in enumerate(scenes):  # and each scene alone
        v1, _, l1, *_ = scripted(*s)
        assert int(l1) == int(l_idx[b]) and torch.allclose(v1, vel[b], rtol=1e-5, atol=1e-6)


def _eager_error(planner, *args, batch=False) -> str:
    with pytest.raises(ValueError) as err:
        (planner.plan_batch if batch else planner.plan)(*args)
    return str(err.value)


@pytest.mark.parametrize("case", ["robot_nan", "goal_inf", "goal_shape", "ped_nan", "mask_dtype", "mask_shape",
                                  "history_shape", "bool_history"])
def test_validation_messages_match_eager(planner, scripted, case):
    rh, rg, ph, pm = demo_scene()
    rh, rg, ph, pm = rh.clone(), rg.clone(), ph.clone(), pm.clone()
    if case == "robot_nan":
        rh[2, 1] = float("nan")
    elif case == "goal_inf":
        rg[0] = float("inf")
    elif case == "goal_shape":
        rg = torch.zeros(3)
    elif case == "ped_nan":
        ph[2, 6, 0] = float("nan")
        ph[2, 1] = float("nan")  # masked (pedestrian 2 is unseen for its first 5 steps): ignored
    elif case == "mask_dtype":
        pm = pm.float()
    elif case == "mask_shape":
        pm = pm[:, :5]
    elif case == "history_shape":
        ph = ph[..., 0]
    elif case == "bool_history":
        rh = rh > 0
    want = _eager_error(planner, rh, rg, ph, pm)
    with pytest.raises(Exception) as err:
        scripted(rh, rg, ph, pm)
    # the same message (the offending values are printed in TorchScript's float format)
    assert want.split(" is not finite")[0] in str(err.value)
    if case == "ped_nan":
        assert "pedestrian 2, step 6" in want


def test_batched_validation_names_the_scene(planner, scripted):
    rh, rg, ph, pm = demo_scene()
    rh, rg, ph, pm = (t.unsqueeze(0).repeat(2, *([1] * t.dim())) for t in (rh, rg, ph, pm))
    ph[1, 0, 4, 1] = float("inf")
    want = _eager_error(planner, rh, rg, ph, pm, batch=True)
    assert "scene 1, pedestrian 0, step 4" in want
    with pytest.raises(Exception, match="scene 1, pedestrian 0, step 4"):
        scripted.plan_batch(rh, rg, ph, pm, None)
    am = torch.ones(2, 3, dtype=torch.bool)
    am[1, 0] = False  # the bad pedestrian is padding now
    scripted.plan_batch(rh, rg, ph, pm, am)
    with pytest.raises(Exception, match="agent_mask: expected a bool tensor"):
        scripted.plan_batch(rh, rg, ph, pm, am.float())


def test_parameters_and_configuration_are_carried(planner, scripted):
    cfg = planner.config
    with torch.no_grad():
        assert torch.equal(scripted.robot_hyper, planner.robot_kernel.hyper())
        assert torch.equal(scripted.ped_hyper, planner.ped_kernel.hyper())
        assert torch.equal(scripted.ped_flex, planner.ped_flex())
        assert torch.equal(scripted.robot_log_flex_prior, torch.log_softmax(planner.robot_flex_logits, -1))
    assert torch.equal(scripted.noncollision_table, noncollision_table(torch.float32, torch.device("cpu")))
    assert torch.equal(scripted.robot_laterals, planner.robot_laterals)
    assert scripted.dt == cfg.dt and scripted.horizon == cfg.horizon and scripted.history == cfg.history
    assert scripted.max_speed == cfg.max_speed and scripted.contact_distance == cfg.contact_distance
    assert scripted.num_robot_bases == cfg.num_robot_bases and scripted.num_ped_bases == cfg.num_ped_bases
    assert scripted.overlap == cfg.overlap and scripted.pointwise_method == cfg.pointwise_method
    assert SIGPConfig.from_dict(json.loads(scripted.config_json)) == cfg
    assert not any(p.requires_grad for p in scripted.parameters())


def test_unsupported_modes_fail_at_export_time(planner):
    with pytest.raises(E.ExportError, match="selection 'full' cannot be exported"):
        E.export_torchscript(planner.replace(selection="full"))
    with pytest.raises(E.ExportError, match="selection 'sampled' cannot be exported with --format export"):
        E.export_program(planner.replace(selection="sampled"))


class _PythonOnlyProposer(HeuristicProposer):
    def forward(self, history, mask, current, endpoint, **options):  # **kwargs: not TorchScript
        return super().forward(history, mask, current, endpoint)


def test_unscriptable_proposer_is_a_clear_error():
    p = SIGPPlanner(SIGPConfig(), proposer=_PythonOnlyProposer(torch.tensor(SIGPConfig().ped_intent_table)))
    with pytest.raises(E.ExportError, match=r"planner.proposer \(_PythonOnlyProposer\) cannot be scripted"):
        E.export_torchscript(p)


def test_learned_proposer_is_scripted_with_the_planner():
    learn = pytest.importorskip("sigp_torch.learn")
    torch.manual_seed(0)
    p = SIGPPlanner(SIGPConfig(), proposer=learn.LearnedProposer(num_intents=4, hidden=16, history=8))
    module = E.export_torchscript(p)
    # n >= 1: LearnedProposer's neighbour pooling fails on n = 0 in eager mode too
    assert_parity(E.parity(p, module, scenes=4, seed=1, max_n=12, min_n=1))


# ---------------------------------------------------------- torch.export
def test_export_program_parity(planner, program):
    module = program.module()
    assert_parity(E.parity(planner, module, scenes=20, seed=21, max_n=40, fixed_history=True))
    rh, rg, ph, pm = demo_scene()
    for n in (0, 1):  # sizes 0 and 1 are not specialised away by torch.export
        ref = planner.plan(rh, rg, ph[:n], pm[:n])
        vel, _, l_idx, k_idx, score, *_ = module(rh, rg, ph[:n], pm[:n])
        assert torch.equal(vel, ref.velocity) and int(l_idx) == int(ref.robot_basis)
        assert k_idx.shape == (n,) and torch.equal(score, ref.score)


def test_export_program_checks_inputs(program):
    module = program.module()
    rh, rg, ph, pm = demo_scene()
    ph = ph.clone()
    ph[0, 0] = float("nan")
    module(rh, rg, ph, pm & ~torch.eye(3, 8, dtype=torch.bool))  # masked NaN: fine
    with pytest.raises(RuntimeError, match="peds_history: an observed entry"):
        module(rh, rg, ph, pm)
    with pytest.raises(RuntimeError, match="robot_goal: is not finite"):
        module(rh, torch.tensor([float("nan"), 0.0]), ph, pm & False)
    with pytest.raises(Exception):  # history shorter than config.history: rejected by the input spec
        module(rh, rg, ph[:, -4:], pm[:, -4:])


def test_traceable_cholesky_equals_eager_per_matrix():
    """The export path's Cholesky (no Python branch on values) gives the eager
    result, and the jitter is chosen per matrix: a hard matrix in the batch
    does not change the others' factors."""
    mats = torch.eye(3).repeat(4, 1, 1) * 2.0
    mats[1] = torch.tensor([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) - 2e-6 * torch.eye(3)
    with pytest.raises(RuntimeError):  # needs a larger jitter than the first attempt's
        torch.linalg.cholesky(mats[1] + 1e-6 * torch.eye(3))
    eager = cholesky_jitter(mats)
    assert torch.equal(cholesky_jitter(mats, traceable=True), eager)
    for i in (0, 2, 3):  # alone or in the batch with the hard matrix: the same factor
        assert torch.equal(eager[i], cholesky_jitter(mats[i:i + 1])[0])
    assert torch.allclose(eager[0], torch.eye(3) * 2.0 ** 0.5, atol=1e-5)
    mats[2] = -torch.eye(3)
    with pytest.raises(ValueError):
        cholesky_jitter(mats)
    out = cholesky_jitter(mats, traceable=True)
    assert bool(torch.isnan(out[2]).all()) and bool(torch.isfinite(out[[0, 1, 3]]).all())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_traceable_cholesky_has_the_eager_layout_so_solves_round_alike(dtype):
    """The export path's factor is laid out like ``cholesky_ex``'s (each matrix column-major):
    a triangular solve reads a row-major factor through another BLAS path, which rounds
    differently in float32 on some CPUs (an AMD EPYC with MKL's AVX2 kernels: 3.6e-7 on these
    solves, 1e-4 relative on a plan's score of ill-conditioned kernels), so values equal entry for
    entry were not enough for the exported plan to equal the eager one."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(2, 3, 9, 9, generator=gen, dtype=torch.float64)
    mats = (a @ a.mT + 1e-3 * torch.eye(9, dtype=torch.float64)).to(dtype)
    eager, traced = cholesky_jitter(mats), cholesky_jitter(mats, traceable=True)
    assert torch.equal(traced, eager) and traced.stride() == eager.stride()
    rhs = torch.randn(2, 3, 9, 4, generator=gen, dtype=torch.float64).to(dtype)
    assert torch.equal(torch.linalg.solve_triangular(traced, rhs, upper=False),
                       torch.linalg.solve_triangular(eager, rhs, upper=False))

# ------------------------------------------------------- fresh process
CHILD = textwrap.dedent("""
    import json, sys

    class Block:  # sigp_torch must not be importable here, even where it is installed
        def find_spec(self, name, path=None, target=None):
            if name == "sigp_torch" or name.startswith("sigp_torch."):
                raise ImportError("blocked for this test: " + name)
            return None

    sys.meta_path.insert(0, Block())
    try:
        import sigp_torch  # noqa: F401
        importable = True
    except ImportError:
        importable = False
    import torch

    art, work = sys.argv[1], sys.argv[2]
    inputs = torch.load(work + "/inputs.pt")
    scripted = torch.jit.load(art + "/planner.pt")
    torch.save(list(scripted(*inputs["single"])), work + "/out_script.pt")
    torch.save(list(scripted.plan_batch(*inputs["batch"])), work + "/out_batch.pt")
    program = torch.export.load(art + "/planner.pt2").module()
    torch.save(list(program(*inputs["single"])), work + "/out_export.pt")
    print(json.dumps({"importable": importable, "loaded": "sigp_torch" in sys.modules,
                      "dt": scripted.dt, "horizon": scripted.horizon}))
""")


def test_fresh_process_loads_without_sigp_torch(tmp_path, artifacts, scripted, program):
    rh, rg, ph, pm = demo_scene()
    single = [rh, rg, ph, pm]
    batch = [rh.unsqueeze(0).repeat(2, 1, 1), rg.unsqueeze(0).repeat(2, 1), ph.unsqueeze(0).repeat(2, 1, 1, 1),
             pm.unsqueeze(0).repeat(2, 1, 1), torch.tensor([[True, True, True], [True, False, True]])]
    want_script = scripted(*single)
    want_batch = scripted.plan_batch(*batch)
    want_export = program.module()(*single)
    work = tmp_path / "io"
    work.mkdir()
    torch.save({"single": single, "batch": batch}, work / "inputs.pt")
    cwd = tmp_path / "empty"
    cwd.mkdir()
    (tmp_path / "child.py").write_text(CHILD)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-I", str(tmp_path / "child.py"), str(artifacts), str(work)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    assert info == {"importable": False, "loaded": False, "dt": 0.4, "horizon": 12}
    assert list(cwd.iterdir()) == []
    for name, want in (("out_script", want_script), ("out_batch", want_batch), ("out_export", want_export)):
        got = torch.load(work / f"{name}.pt")
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and torch.equal(g, w), name


# ------------------------------------------------------------------- CLI
def test_cli_export_and_parity(tmp_path, capsys):
    out = tmp_path / "planner.pt"
    threads = torch.get_num_threads()
    assert sigp_main(["export", "--out", str(out), "--parity", "4", "--max-peds", "10"]) == 0
    assert torch.get_num_threads() == threads
    text = capsys.readouterr().out
    assert "parity (torchscript) on 4 scenes" in text and "PASS" in text
    module = torch.jit.load(str(out))
    assert module.selection == "star"
    assert sigp_main(["export", "--out", str(out), "--selection", "full"]) == 2
    assert "selection 'full' cannot be exported" in capsys.readouterr().err
    assert sigp_main(["export", "--out", str(out), "--checkpoint", str(tmp_path / "missing.pt")]) == 2
    assert "missing.pt" in capsys.readouterr().err


def test_sigp_cli_has_export():
    from sigp_torch.cli import build_parser

    args = build_parser().parse_args(["export", "--out", "x.pt", "--format", "export"])
    assert args.func is E.cmd_export and args.format == "export"
    assert args.checkpoint == "default" and args.robot is None  # the default robot with the default crowd model


def test_export_latency(planner, program, monkeypatch):
    from sigp_torch import benchmark

    monkeypatch.setattr(E, "export_program", lambda p: program)  # traced once for this module
    res = benchmark.export_latency(planner, n=14, scenes=2, repeats=6)
    assert res["n"] == 14 and res["threads"] == 1
    for name in ("eager_ms", "scripted_ms", "exported_ms"):
        assert res[name] > 0


# ------------------------------------------------------------------- C++
def read_scene_txt(path: Path):
    """Python reader of the ``tests/cpp`` scene format (see ``scene.txt``)."""
    toks = []
    for line in path.read_text().splitlines():
        toks += line.split("#", 1)[0].split()
    it = iter(toks)

    def expect(word):
        got = next(it)
        assert got == word, (word, got)

    expect("robot_history")
    m_r = int(next(it))
    rh = torch.tensor([[float(next(it)), float(next(it))] for _ in range(m_r)])
    expect("robot_goal")
    rg = torch.tensor([float(next(it)), float(next(it))])
    expect("peds")
    n, m = int(next(it)), int(next(it))
    rows = [[float(next(it)) for _ in range(3)] for _ in range(n * m)]
    t = torch.tensor(rows, dtype=torch.float64).reshape(n, m, 3)
    radius = None
    if next(it, None) == "peds_radius":
        radius = torch.tensor([float(next(it)) for _ in range(n)])
    return rh, rg, t[..., :2].float(), t[..., 2] != 0, radius


@pytest.fixture(scope="module")
def cpp_tools():
    """``(cmake, g++)``; skips (before anything is exported) when either is missing."""
    cmake = shutil.which("cmake")
    gxx = shutil.which("g++") or shutil.which("c++")
    if cmake is None or gxx is None:
        missing = " and ".join(name for name, tool in (("cmake", cmake), ("g++", gxx)) if tool is None)
        pytest.skip(f"building tests/cpp needs cmake and g++ ({missing} not found on PATH)")
    return cmake, gxx


@pytest.mark.cpp
def test_cpp_loader_matches_python(cpp_tools, tmp_path, artifacts, planner, scripted, record_property):
    cmake, gxx = cpp_tools
    build = tmp_path / "build"
    t0 = time.perf_counter()
    steps = [[cmake, "-S", str(CPP_DIR), "-B", str(build), f"-DCMAKE_PREFIX_PATH={torch.utils.cmake_prefix_path}",
              f"-DCMAKE_CXX_COMPILER={gxx}", "-DCMAKE_BUILD_TYPE=Release"],
             [cmake, "--build", str(build), "-j", str(os.cpu_count() or 2)]]
    for cmd in steps:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    took = time.perf_counter() - t0
    record_property("cpp_build_seconds", round(took, 1))
    print(f"\nC++ loader: configure + build took {took:.1f} s")
    scene = CPP_DIR / "scene.txt"
    proc = subprocess.run([str(build / "plan_scene"), str(artifacts / "planner.pt"), str(scene)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = {line.split()[0]: line.split()[1:] for line in proc.stdout.splitlines() if line.strip()}
    rh, rg, ph, pm, _ = read_scene_txt(scene)
    ref = planner.plan(rh, rg, ph, pm)
    vel, _, l_idx, k_idx, score, feasible, risk = scripted(rh, rg, ph, pm)
    assert torch.equal(vel, ref.velocity)
    cpp_vel = torch.tensor([float(v) for v in got["velocity"]])
    assert torch.allclose(cpp_vel, vel, rtol=1e-6, atol=1e-7), (cpp_vel, vel)
    assert int(got["robot_basis"][0]) == int(l_idx)
    assert [int(k) for k in got["ped_bases"]] == k_idx.tolist() and k_idx[3] == -1
    assert abs(float(got["score"][0]) - float(score)) <= 1e-6 * max(1.0, abs(float(score)))
    assert int(got["feasible"][0]) == int(feasible) and abs(float(got["feasible"][2]) - float(risk)) <= 1e-6
    assert got["horizon"] == ["12", "dt", "0.4"]
    # a bad scene gives the module's message through libtorch
    bad = tmp_path / "bad.txt"
    bad.write_text(scene.read_text().replace("0.2 4.0 1", "nan 4.0 1", 1))
    proc = subprocess.run([str(build / "plan_scene"), str(artifacts / "planner.pt"), str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "peds_history: pedestrian 0, step 3 is not finite" in proc.stderr
    # each person's radius, as an optional fifth input
    sized = tmp_path / "sized.txt"
    sized.write_text(scene.read_text() + "\npeds_radius 0.9 0.9 0.9 0.3\n")
    proc = subprocess.run([str(build / "plan_scene"), str(artifacts / "planner.pt"), str(sized)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = {line.split()[0]: line.split()[1:] for line in proc.stdout.splitlines() if line.strip()}
    rh, rg, ph, pm, radius = read_scene_txt(sized)
    ref_r = planner.plan(rh, rg, ph, pm, peds_radius=radius)
    assert abs(float(ref_r.score) - float(ref.score)) > 1e-3  # the radii changed the plan's score
    assert torch.allclose(torch.tensor([float(v) for v in got["velocity"]]), ref_r.velocity, rtol=1e-6, atol=1e-7)
    assert abs(float(got["score"][0]) - float(ref_r.score)) <= 1e-6 * max(1.0, abs(float(ref_r.score)))
    assert int(got["robot_basis"][0]) == int(ref_r.robot_basis)


def test_cli_export_takes_config_overrides(tmp_path, capsys):
    """``sigp export --sigp KEY=VALUE``: the exported module plans with the changed
    config (a crowd-kernel value included: the module's kernel holds the new noise),
    and bad keys or values are one-line errors naming them."""
    out = tmp_path / "planner.pt"
    assert sigp_main(["export", "--checkpoint", "none", "--out", str(out),
                      "--sigp", "ped_noise_scale=0.05", "--sigp", "max_collision_prob=0.2"]) == 0
    module = torch.jit.load(str(out))
    want = SIGPPlanner(SIGPConfig(ped_noise_scale=0.05, max_collision_prob=0.2)).eval()
    assert float(module.max_collision_prob) == pytest.approx(0.2)
    from sigp_torch.scenes import demo_scene
    rh, goal, peds, mask = demo_scene()
    got = module(rh, goal, peds, mask)
    ref = want.plan(rh, goal, peds, mask)
    assert torch.allclose(got[0], ref.velocity, rtol=1e-5, atol=1e-6)
    plain = SIGPPlanner(SIGPConfig()).eval().plan(rh, goal, peds, mask)  # the change reaches the plan's score
    assert not torch.allclose(ref.score, plain.score)
    assert torch.allclose(got[4], ref.score, rtol=1e-5, atol=1e-6)
    capsys.readouterr()
    assert sigp_main(["export", "--checkpoint", "none", "--out", str(out), "--sigp", "bogus=1"]) == 2
    err = capsys.readouterr().err
    assert "unknown SIGPConfig field(s) ['bogus']" in err and len(err.strip().splitlines()) == 1
    assert sigp_main(["export", "--checkpoint", "none", "--out", str(out), "--sigp", "ped_noise_scale=-1"]) == 2
    assert "SIGPConfig.ped_noise_scale" in capsys.readouterr().err
    assert sigp_main(["export", "--checkpoint", "none", "--out", str(out), "--sigp", "ped_noise_scale"]) == 2
    assert "--sigp expects KEY=VALUE" in capsys.readouterr().err


def test_parity_reports_the_first_plan_apart():
    """``parity``'s ms per plan is the median after the first call (a TorchScript module
    compiles on it: 1-2 s, which averaged over 20-100 scenes read as 40-190 ms per plan)."""
    from sigp_torch.parity import _steady_ms
    assert _steady_ms([1.5, 0.004, 0.002, 0.003]) == pytest.approx(3.0)
    assert _steady_ms([0.5]) == pytest.approx(500.0)
    assert _steady_ms([]) == 0.0
    planner = SIGPPlanner(SIGPConfig()).eval()
    res = E.parity(planner, E.export_torchscript(planner), 3, seed=0, max_n=4)
    assert res["ok"] and res["module_first_ms"] > 0 and res["eager_first_ms"] > 0
    assert res["module_ms_per_plan"] > 0 and res["eager_ms_per_plan"] > 0
