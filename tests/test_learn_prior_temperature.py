"""The learned proposer's prior temperature and its choice on validation (``training.prior_temperature``)."""
import math
from pathlib import Path

import pytest
import torch

from sigp_torch.checkpoint import load_planner
from sigp_torch.learn import LearnedProposer

pytest.importorskip("lightning")
pytest.importorskip("jsonargparse")
pytestmark = [pytest.mark.filterwarnings("ignore:LightningCLI.s args parameter"),
              pytest.mark.filterwarnings("ignore:(?s).*skip_none")]

TINY = Path(__file__).resolve().parents[1] / "configs" / "train" / "tiny.yaml"


def _inputs():
    torch.manual_seed(0)
    hist = torch.cumsum(torch.randn(1, 4, 8, 2) * 0.1 + 0.4, -2)
    mask = torch.ones(1, 4, 8, dtype=torch.bool)
    return hist, mask, hist[..., -1, :], hist[..., -1, :] + 4 * (hist[..., -1, :] - hist[..., -2, :])


def test_temperature_scales_the_logits_and_keeps_the_goals():
    prop = LearnedProposer(num_intents=6, hidden=8, depth=1, social=False)
    torch.nn.init.normal_(prop.head.weight, std=0.3)
    args = _inputs()
    goals1, lp1 = prop(*args)
    feats, _, _ = prop.features(*args)
    logits = prop.head(prop.trunk(feats)).reshape(1, 4, 6, 5)[..., 4]
    for t in (0.0, 0.5, 2.0):
        prop.set_prior_temperature(t)
        goals, lp = prop(*args)
        torch.testing.assert_close(goals, goals1)
        want = logits * t - torch.logsumexp(logits * t, -1, keepdim=True)  # independent of log_softmax
        torch.testing.assert_close(lp, want)
    prop.set_prior_temperature(0.0)
    torch.testing.assert_close(prop(*args)[1], torch.full((1, 4, 6), -math.log(6.0)))
    assert prop.spec()["kwargs"]["prior_temperature"] == 0.0
    prop.set_prior_temperature(1.0)
    assert "prior_temperature" not in prop.spec()["kwargs"]  # the default spec, as before
    torch.testing.assert_close(prop(*args)[1], lp1, rtol=0, atol=0)
    with pytest.raises(ValueError, match="prior_temperature"):
        LearnedProposer(prior_temperature=-1.0)
    scripted = torch.jit.script(LearnedProposer(num_intents=6, hidden=8, depth=1, prior_temperature=0.5))
    assert scripted(*args)[1].shape == (1, 4, 6)


def test_choose_takes_the_lowest_score_and_the_larger_temperature_on_ties():
    from training.prior_temperature import choose

    rows = [{"temperature": 0.0, "val/ade": 0.5}, {"temperature": 0.5, "val/ade": 0.4},
            {"temperature": 1.0, "val/ade": 0.4}]
    assert choose(rows) == 1.0
    assert choose(rows[:2]) == 0.5


def test_tool_validates_each_temperature_and_writes_the_choice(tmp_path):
    from training.cli import main as fit
    from training.prior_temperature import main

    export = tmp_path / "tiny.pt"
    conf = ["--config", str(TINY), f"--trainer.default_root_dir={tmp_path}",
            f"--trainer.logger.init_args.save_dir={tmp_path}", f"--model.export_path={export}",
            "--trainer.enable_progress_bar=false"]
    fit(args=["fit", *conf, "--trainer.max_epochs=1"])
    out = tmp_path / "chosen.pt"
    res = main(["--checkpoint", str(export), "--out", str(out), "--temperatures", "0", "1", "--", *conf])
    assert [r["temperature"] for r in res["scores"]] == [0.0, 1.0]
    assert res["chosen"] in (0.0, 1.0) and all("val/ade" in r for r in res["scores"])
    chosen = load_planner(out)
    assert chosen.proposer.prior_temperature == res["chosen"]
    # temperature 1 is the trained checkpoint itself: its validation equals a second run's
    again = main(["--checkpoint", str(export), "--out", str(tmp_path / "again.pt"), "--temperatures", "1", "--", *conf])
    assert again["scores"][0]["val/ade"] == pytest.approx(res["scores"][1]["val/ade"], rel=1e-9)
    with pytest.raises(SystemExit):
        main(["--checkpoint", str(export), "--out", str(out), "--", "--config", str(TINY),
              "--model.planner.init_args.config.ped_track_noise=1.0"])
