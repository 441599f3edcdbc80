"""``sigp_torch.export_passes``: the graph passes of the ``torch.export`` program
change no value (the optimised program equals the unoptimised one bit for bit
and the eager planner within the parity tolerance), leave fewer nodes, and the
traceable Cholesky has no ``torch.cond``."""
import pytest
import torch

from sigp_torch import SIGPConfig
from sigp_torch import export as E
from sigp_torch import export_passes as P
from sigp_torch.parity import parity_scene
from test_export import trained_like  # parameters moved off their defaults


@pytest.fixture(scope="module")
def planner():
    return trained_like()


@pytest.fixture(scope="module")
def programs(planner):
    """(unoptimised, optimised) programs of the same planner."""
    return E.export_program(planner, optimise=False), E.export_program(planner)


def scenes(cfg, count: int, seed: int):
    gen = torch.Generator().manual_seed(seed)
    out = []
    for s in range(count):
        n = [0, 1, 2, 14, 40][s % 5]
        out.append(parity_scene(gen, n, cfg.torch_dtype, cfg.history, dt=cfg.dt,
                                m=cfg.history + s % 3, m_r=cfg.robot_history + s % 2))
    return out


def test_optimised_program_is_bit_identical(planner, programs):
    raw, opt = (p.module() for p in programs)
    with torch.no_grad():
        for sc in scenes(planner.config, 25, seed=4):
            for a, b in zip(raw(*sc), opt(*sc)):
                assert a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b)


def test_optimised_program_has_fewer_nodes_and_no_cond(programs):
    raw, opt = programs
    assert P.node_count(opt) <= 0.85 * P.node_count(raw)
    targets = {n.target for n in opt.graph.nodes if n.op == "call_function"}
    assert torch.ops.higher_order.cond not in targets
    assert torch.ops.aten._assert_tensor_metadata.default not in targets
    # the folded constants are program constants; the trained parameters stay buffers
    assert any(name.startswith("folded_") for name in opt.constants)
    assert set(raw.state_dict) == set(opt.state_dict)


def test_optimised_program_saves_and_loads(tmp_path, planner, programs):
    _, opt = programs
    torch.export.save(opt, str(tmp_path / "p.pt2"))
    loaded = torch.export.load(str(tmp_path / "p.pt2")).module()
    module = opt.module()
    with torch.no_grad():
        for sc in scenes(planner.config, 5, seed=9):
            for a, b in zip(module(*sc), loaded(*sc)):
                assert torch.equal(a, b)
    res = E.parity(planner, loaded, scenes=20, seed=13, max_n=40, fixed_history=True)
    assert res["ok"], res["mismatches"]


@pytest.mark.parametrize("changes", [{"dtype": "float64"}, {"overlap": "paper-joint"},
                                     {"overlap_substeps": 3}])
def test_optimised_program_parity_other_configs(changes):
    planner = trained_like(SIGPConfig(**changes))
    module = E.export_program(planner).module()
    res = E.parity(planner, module, scenes=8, seed=17, max_n=20, fixed_history=True,
                   rtol=1e-10 if changes.get("dtype") == "float64" else 1e-5)
    assert res["ok"], res["mismatches"]


def test_input_checks_survive_the_passes(programs):
    module = programs[1].module()
    rh = torch.zeros(2, 2)
    rg = torch.tensor([float("nan"), 0.0])
    with pytest.raises(RuntimeError, match="robot_goal: is not finite"):
        module(rh, rg, torch.zeros(0, 8, 2), torch.zeros(0, 8, dtype=torch.bool))
    with pytest.raises(Exception):  # history shorter than config.history: the input spec
        module(rh, torch.zeros(2), torch.zeros(1, 4, 2), torch.ones(1, 4, dtype=torch.bool))


def test_folding_keeps_random_and_input_dependent_nodes():
    class M(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("w", torch.arange(6.0).reshape(2, 3))

        def forward(self, x):
            k = torch.softmax(self.w * 2.0, -1).sum(0)  # input-independent: folded
            return x * k + torch.rand(3) * 0.0, k.unsqueeze(0)

    ep = torch.export.export(M(), (torch.ones(3),), strict=False)
    opt = P.optimise(torch.export.export(M(), (torch.ones(3),), strict=False))
    targets = [str(n.target) for n in opt.graph.nodes if n.op == "call_function"]
    assert "aten.softmax.int" not in targets and "aten._softmax.default" not in targets
    assert any("rand" in t for t in targets)  # not folded: a fresh draw each call
    x = torch.randn(3)
    for a, b in zip(ep.module()(x), opt.module()(x)):
        assert torch.equal(a, b)


def test_direct_module_is_bit_identical_and_calls_no_opoverload(tmp_path, planner, programs):
    """``direct_module`` (what ``export.load`` returns for a ``.pt2``) runs the same
    kernels: every output equals the plain module's bit for bit, and its graph
    holds no ``OpOverload`` targets any more."""
    _, opt = programs
    plain = opt.module()
    direct = P.direct_module(opt)
    left = [n.target for n in direct.graph.nodes
            if n.op == "call_function" and isinstance(n.target, torch._ops.OpOverload)]
    assert not left
    assert sum(1 for n in direct.graph.nodes if n.op == "call_function") == P.node_count(opt)
    with torch.no_grad():
        for sc in scenes(planner.config, 15, seed=21):
            for a, b in zip(plain(*sc), direct(*sc)):
                assert a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b)
    torch.export.save(opt, str(tmp_path / "p.pt2"))
    loaded = E.load(str(tmp_path / "p.pt2"))
    assert not any(isinstance(n.target, torch._ops.OpOverload) for n in loaded.graph.nodes)
    with torch.no_grad():
        for sc in scenes(planner.config, 5, seed=22):
            for a, b in zip(plain(*sc), loaded(*sc)):
                assert torch.equal(a, b)
    # the in-graph input checks and the input spec still speak
    rh = torch.zeros(2, 2)
    with pytest.raises(RuntimeError, match="robot_goal: is not finite"):
        loaded(rh, torch.tensor([float("nan"), 0.0]), torch.zeros(0, 8, 2), torch.zeros(0, 8, dtype=torch.bool))
    with pytest.raises(Exception):
        loaded(rh, torch.zeros(2), torch.zeros(1, 4, 2), torch.ones(1, 4, dtype=torch.bool))
