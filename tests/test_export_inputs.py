"""``sigp_torch.export_inputs``: a loaded ``torch.export`` planner program refuses
bad input in one line naming the argument (count, type, dtype, shape, the
program's own size bounds, sizes shared between inputs), before the program's
own checks; good input plans exactly as the program does without the check."""
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import export as E
from sigp_torch import export_inputs as I


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(path of a four-input program, path of a five-input one, history)."""
    planner = SIGPPlanner(SIGPConfig()).eval()
    d = tmp_path_factory.mktemp("programs")
    four, five = str(d / "four.pt2"), str(d / "five.pt2")
    E.save(planner, four, fmt="export")
    E.save(planner, five, fmt="export", peds_radius=True)
    return four, five, planner.config.history


def scene(n=3, m=8):
    return (torch.zeros(m, 2), torch.tensor([5.0, 0.0]), torch.zeros(n, m, 2) + torch.tensor([2.0, 1.0]),
            torch.ones(n, m, dtype=torch.bool))


BAD = [
    (lambda rh, rg, ph, pm: (rh, rg, ph), TypeError,
     "the planner program takes 4 inputs (robot_history, robot_goal, peds_history, peds_mask), got 3"),
    (lambda rh, rg, ph, pm: (rh, rg, ph, pm, torch.zeros(3)), TypeError,
     "the planner program takes 4 inputs (robot_history, robot_goal, peds_history, peds_mask), got 5 "
     "(this program has no peds_radius input: export it with --peds-radius)"),
    (lambda rh, rg, ph, pm: (rh.numpy(), rg, ph, pm), TypeError,
     "robot_history: expected a torch.Tensor, got ndarray"),
    (lambda rh, rg, ph, pm: (rh.bool(), rg, ph, pm), ValueError,
     "robot_history: expected real numbers, got dtype torch.bool"),
    (lambda rh, rg, ph, pm: (rh, rg.to(torch.complex64), ph, pm), ValueError,
     "robot_goal: expected real numbers, got dtype torch.complex64"),
    (lambda rh, rg, ph, pm: (torch.zeros(8, 3), rg, ph, pm), ValueError,
     "robot_history: expected shape (m_r, 2), got (8, 3)"),
    (lambda rh, rg, ph, pm: (rh[:0], rg, ph, pm), ValueError,
     "robot_history: expected shape (m_r, 2) with m_r >= 1 (the program's bound), got (0, 2)"),
    (lambda rh, rg, ph, pm: (rh, torch.zeros(3), ph, pm), ValueError,
     "robot_goal: expected shape (2,), got (3,)"),
    (lambda rh, rg, ph, pm: (rh, rg, ph[:, :4], pm[:, :4]), ValueError,
     "peds_history: expected shape (n, m, 2) with m >= 8 (the program's bound), got (3, 4, 2)"),
    (lambda rh, rg, ph, pm: (rh, rg, ph[0], pm), ValueError,
     "peds_history: expected shape (n, m, 2), got (8, 2)"),
    (lambda rh, rg, ph, pm: (rh, rg, ph, pm.float()), ValueError,
     "peds_mask: expected a bool tensor (True = observed), got dtype torch.float32"),
    (lambda rh, rg, ph, pm: (rh, rg, ph, pm[:2]), ValueError,
     "peds_mask: n = 2 does not match peds_history's 3; expected shape (n, m) matching it, got (2, 8)"),
    (lambda rh, rg, ph, pm: (rh, rg, torch.zeros(3, 9, 2), torch.ones(3, 10, dtype=torch.bool)), ValueError,
     "peds_mask: m = 10 does not match peds_history's 9; expected shape (n, m) matching it, got (3, 10)"),
]


@pytest.mark.parametrize("make, kind, message", BAD)
def test_bad_input_is_one_line_naming_the_argument(saved, make, kind, message):
    module = E.load(saved[0])
    with pytest.raises(kind) as err:
        module(*make(*scene()))
    assert str(err.value) == message


def test_keywords_are_refused_in_one_line(saved):
    rh, rg, ph, pm = scene()
    with pytest.raises(TypeError, match=r"^the planner program takes its inputs by position \(robot_history, "
                                        r"robot_goal, peds_history, peds_mask\), got the keyword 'peds_mask'$"):
        E.load(saved[0])(rh, rg, ph, peds_mask=pm)


def test_the_radius_program_checks_its_fifth_input(saved):
    module = E.load(saved[1])
    rh, rg, ph, pm = scene()
    module(rh, rg, ph, pm, torch.full([3], 0.3))  # runs
    with pytest.raises(ValueError) as err:
        module(rh, rg, ph, pm, torch.full([2], 0.3))
    assert str(err.value) == ("peds_radius: n = 2 does not match peds_history's 3; expected shape (n,) "
                              "matching it, got (2,)")
    with pytest.raises(TypeError, match=r"takes 5 inputs .*peds_radius\), got 4$"):
        module(rh, rg, ph, pm)


def test_good_input_plans_as_the_unchecked_program(saved):
    """The check reads metadata only: outputs equal the program's without it, bit
    for bit, on sizes at the program's bounds (n = 0, m = history, m_r = 1) and above."""
    checked = E.load(saved[0])
    program = torch.export.load(saved[0])
    plain = program.module()
    gen = torch.Generator().manual_seed(0)
    for n, m, m_r in ((0, 8, 1), (1, 8, 8), (5, 11, 3)):
        rh = torch.randn(m_r, 2, generator=gen)
        rg = torch.randn(2, generator=gen) * 6.0
        ph = torch.randn(n, m, 2, generator=gen) * 3.0
        pm = torch.rand(n, m, generator=gen) > 0.2
        for a, b in zip(checked(rh, rg, ph, pm), plain(rh, rg, ph, pm)):
            assert torch.equal(a, b)
    # integer and float64 positions are the program's to convert (as the eager planner does)
    rh, rg, ph, pm = torch.zeros(8, 2), torch.tensor([6.0, -2.0]), torch.tensor([[[3.0, 1.0]] * 8]), \
        torch.ones(1, 8, dtype=torch.bool)
    want = plain(rh, rg, ph, pm)
    for cast in (torch.int64, torch.float64):
        for a, b in zip(checked(rh.to(cast), rg.to(cast), ph.to(cast), pm), want):
            assert torch.equal(a, b)
    specs = I.program_inputs(program)
    assert [s.name for s in specs] == list(I.PROGRAM_INPUTS[:4])
    assert specs[2].dims[1][1] == saved[2] and specs[2].dims[2] == 2 and specs[3].is_bool


def test_other_programs_get_no_check():
    class M(torch.nn.Module):
        def forward(self, x):
            return x * 2.0

    ep = torch.export.export(M(), (torch.ones(3),), strict=False)
    assert I.program_inputs(ep) is None and I.check_hook(ep) is None
    module = ep.module()
    before = len(module._forward_pre_hooks)
    assert I.guard(module, ep) is module and len(module._forward_pre_hooks) == before
    assert torch.equal(module(torch.ones(3)), torch.full([3], 2.0))
