"""``sigp_torch.export_passes``: the graph passes of the ``torch.export`` program
change no value (the optimised program equals the unoptimised one bit for bit
and the eager planner within the parity tolerance), leave fewer nodes, and the
traceable Cholesky has no ``torch.cond``."""
import operator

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


def test_optimised_program_has_fewer_nodes_and_one_cond(programs):
    raw, opt = programs
    # (0.85 before the robot's conditioning moved into a ``torch.cond`` branch, which the passes leave alone)
    assert P.node_count(opt) <= 0.9 * P.node_count(raw)
    conds = [n for n in opt.graph.nodes if n.op == "call_function" and n.target is torch.ops.higher_order.cond]
    # the kept goal-frame bases or the robot's conditioning (``robot_frame._traced_frame_bases``); the
    # traceable Cholesky has none, in the graph or in either branch
    assert len(conds) == 1
    for branch in conds[0].args[1:3]:
        sub = getattr(opt.graph_module, branch.target)
        assert not any(n.target is torch.ops.higher_order.cond for n in sub.graph.nodes)
    kept = getattr(opt.graph_module, conds[0].args[1].target)
    assert not any("cholesky" in str(n.target) for n in kept.graph.nodes)
    targets = {n.target for n in opt.graph.nodes if n.op == "call_function"}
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
                                     {"overlap_substeps": 3}, {"escape_headings": 0},
                                     {"escape_headings": 0, "evasive_moves": ()}])
def test_optimised_program_parity_other_configs(changes):
    planner = trained_like(SIGPConfig(**changes))
    module = E.export_program(planner).module()
    res = E.parity(planner, module, scenes=8, seed=17, max_n=20, fixed_history=True,
                   rtol=1e-10 if changes.get("dtype") == "float64" else 1e-5)
    assert res["ok"], res["mismatches"]
    cfg = planner.config
    rh, _, ph, pm = parity_scene(torch.Generator().manual_seed(2), 5, cfg.torch_dtype, cfg.history, dt=cfg.dt,
                                 m=cfg.history, m_r=cfg.robot_history)
    for dist in (1.5, 8.0):  # within every speed's reach of the goal, and beyond it
        rg = rh[-1] + dist * torch.tensor([0.8, 0.6], dtype=rh.dtype)
        with torch.no_grad():
            ref, out = planner.plan(rh, rg, ph, pm), module(rh, rg, ph, pm)
        assert int(out[2]) == int(ref.robot_basis)
        torch.testing.assert_close(out[0], ref.velocity, rtol=1e-5, atol=1e-6)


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
    graphs = [m for m in direct.modules() if isinstance(m, torch.fx.GraphModule)]
    assert len(graphs) == 3  # the graph and its ``torch.cond``'s two branches
    left = [n.target for g in graphs for n in g.graph.nodes
            if n.op == "call_function" and isinstance(n.target, torch._ops.OpOverload)]
    assert not left
    # the program's own branches are left as they were
    assert all(isinstance(n.target, torch._ops.OpOverload) for n in opt.graph_module.false_graph_0.graph.nodes
               if n.op == "call_function" and n.target is not operator.getitem)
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


def test_kept_goal_frame_bases_in_the_program_only_out_of_reach(planner, programs):
    """The program's ``torch.cond`` takes the kept goal-frame bases exactly where
    the eager plan does (goal 1 mm past every speed's reach and far beyond; not
    1 mm short of it or at the robot): poisoning the kept mean in the unoptimised
    program's buffers changes its plan there only, and the optimised program
    (the loaded form too) plans as the eager planner does on both sides."""
    raw, opt = programs
    poisoned = raw.module()
    # every kept basis 1 m further along the goal direction (a new tensor: the modules share the program's)
    poisoned.robot_frame_mean = poisoned.robot_frame_mean + 1.0
    plain, loaded = raw.module(), P.direct_module(opt)
    cfg = planner.config
    with torch.no_grad():
        reach = float(planner.params().robot_frame_reach)
    gen = torch.Generator().manual_seed(5)
    base = parity_scene(gen, 6, cfg.torch_dtype, cfg.history, dt=cfg.dt, m=cfg.history, m_r=cfg.robot_history)
    rh, _, ph, pm = base
    for dist, kept in ((reach + 1e-3, True), (reach * 3.0, True), (reach - 1e-3, False), (0.0, False)):
        rg = rh[-1] + dist * torch.tensor([0.6, -0.8], dtype=rh.dtype)
        with torch.no_grad():
            ref = planner.plan(rh, rg, ph, pm)
            a, b = plain(rh, rg, ph, pm), poisoned(rh, rg, ph, pm)
            assert torch.equal(a[1], b[1]) != kept  # the chosen mean
            for x, y in zip(a, opt.module()(rh, rg, ph, pm)):  # the passes, inside the branches too
                assert torch.equal(x, y)
            for out in (opt.module()(rh, rg, ph, pm), loaded(rh, rg, ph, pm)):
                assert int(out[2]) == int(ref.robot_basis)
                torch.testing.assert_close(out[0], ref.velocity, rtol=1e-5, atol=1e-6)
                torch.testing.assert_close(out[1], ref.robot_mean, rtol=1e-5, atol=1e-5)


def test_fold_branches_folds_inside_a_cond_and_the_program_saves(tmp_path):
    """A ``torch.cond`` branch's nodes that read only buffers and literals are
    evaluated once and passed in as constants (both branches take the new
    operands); values equal the unoptimised program's on both sides of the
    condition, and the program saves and loads."""
    class M(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("w", torch.arange(6.0).reshape(2, 3))

        def forward(self, x):
            def heavy(x_, w_):
                return (x_ * torch.softmax(w_ * 2.0, -1).sum(0) + torch.arange(3.0).exp(),)

            def light(x_, w_):
                return (x_ - 1.0,)
            return torch.cond(x.sum() > 0, heavy, light, (x, self.w))[0]

    raw = torch.export.export(M(), (torch.ones(3),), strict=False)
    opt = P.optimise(torch.export.export(M(), (torch.ones(3),), strict=False))
    cond = next(n for n in opt.graph.nodes if n.target is torch.ops.higher_order.cond)
    heavy = getattr(opt.graph_module, cond.args[1].target)
    targets = [str(n.target) for n in heavy.graph.nodes if n.op == "call_function"]
    assert not any("softmax" in t or "exp" in t or "arange" in t for t in targets)
    assert len(cond.args[3]) > 2  # the folded values, as operands
    torch.export.save(opt, str(tmp_path / "m.pt2"))
    loaded = E.load(str(tmp_path / "m.pt2"))
    for x in (torch.tensor([1.0, 2.0, -0.5]), torch.tensor([-1.0, -2.0, 0.5])):
        want = raw.module()(x)
        for got in (opt.module()(x), loaded(x)):
            assert torch.equal(want, got)
