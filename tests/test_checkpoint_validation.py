"""Checkpoint loading validates everything before building: values, shapes, sizes, types, files."""
import copy
import os
from pathlib import Path

import pytest
import torch

from sigp_torch import SIGPPlanner
from sigp_torch.checkpoint import (load_crowd_model, load_planner, read_checkpoint, save_navigation_settings,
                                   save_planner)
from sigp_torch.checkpoint_format import checkpoint_path, navigation_settings, shipped_checkpoint_names
from sigp_torch.export import export_torchscript
from sigp_torch.learn import LearnedProposer


@pytest.fixture(scope="module")
def shipped():
    return torch.load(os.path.join(os.path.dirname(__file__), "..", "checkpoints", "default.pt"),
                      weights_only=True)


def _write(tmp_path, data, name="ck.pt"):
    p = tmp_path / name
    torch.save(data, p)
    return p


def _edit(shipped, fn):
    data = copy.deepcopy(shipped)
    fn(data)
    return data


@pytest.mark.parametrize("value, needle", [(float("inf"), "non-finite"), (1e30, "outside"),
                                           (float("nan"), "non-finite"), (-1e30, "outside")])
def test_bad_flexibility_values_are_refused(tmp_path, shipped, value, needle):
    data = _edit(shipped, lambda d: d["state_dict"]["crowd.raw_flex"].fill_(value))
    p = _write(tmp_path, data)
    for load in (load_planner, load_crowd_model, lambda q: SIGPPlanner.from_checkpoint(q, crowd_only=True)):
        with pytest.raises(ValueError, match=f"crowd.raw_flex.*{needle}|{needle}.*crowd.raw_flex") as err:
            load(p)
        assert str(p) in str(err.value)


def test_nan_network_weight_is_refused_naming_it(tmp_path, shipped):
    data = _edit(shipped, lambda d: d["state_dict"]["crowd.proposer.head.weight"].__setitem__((0, 0), float("nan")))
    with pytest.raises(ValueError, match=r"proposer\.head\.weight.*non-finite"):
        load_planner(_write(tmp_path, data))


def test_missing_or_misshaped_parameter_is_never_dropped(tmp_path, shipped):
    data = _edit(shipped, lambda d: d["state_dict"].pop("crowd.kernel.raw_noise_scale"))
    p = _write(tmp_path, data)
    with pytest.raises(ValueError, match="crowd.kernel.raw_noise_scale"):
        SIGPPlanner.from_checkpoint(p, max_speed=1.5)
    data = _edit(shipped, lambda d: d["state_dict"].__setitem__("raw_robot_flex", torch.zeros(3)))
    with pytest.raises(ValueError, match="raw_robot_flex.*shape"):
        SIGPPlanner.from_checkpoint(_write(tmp_path, data, "b.pt"), max_speed=1.5)
    # a config change that reshapes a learned parameter is an error naming it, not untrained defaults
    with pytest.raises(ValueError, match="crowd.raw_flex"):
        load_planner(None, ped_flex_scales=(0.1, 0.2, 0.3))
    ok = SIGPPlanner.from_checkpoint(None, max_speed=1.5)
    ref = load_planner(None)
    assert ok.config.max_speed == 1.5
    torch.testing.assert_close(ok.ped_flex(), ref.ped_flex())


def test_huge_declared_proposer_is_refused_before_allocating(tmp_path, shipped, monkeypatch):
    built = []
    orig = LearnedProposer.__init__

    def spy(self, *a, **k):
        built.append(k)
        orig(self, *a, **k)

    monkeypatch.setattr(LearnedProposer, "__init__", spy)
    data = _edit(shipped, lambda d: d["proposer"]["kwargs"].__setitem__("hidden", 10 ** 7))
    with pytest.raises(ValueError, match="hidden=10000000 is outside"):
        load_planner(_write(tmp_path, data))
    data = _edit(shipped, lambda d: d["proposer"]["kwargs"].__setitem__("hidden", 4096))
    with pytest.raises(ValueError, match=r"proposer\.trunk\.0\.weight.*shape"):
        load_planner(_write(tmp_path, data, "c.pt"))
    data = _edit(shipped, lambda d: d["proposer"]["kwargs"].__setitem__("layers", 3))
    with pytest.raises(ValueError, match="unknown proposer argument 'layers'"):
        load_planner(_write(tmp_path, data, "d.pt"))
    assert built == []


@pytest.mark.parametrize("kwargs", [{}, {"social": False}, {"hidden": 16, "depth": 3, "num_intents": 4},
                                    {"history": 5, "social_hidden": 7}])
def test_declared_shapes_match_the_built_proposer(kwargs):
    real = {k: tuple(v.shape) for k, v in LearnedProposer(**kwargs).state_dict().items()}
    assert LearnedProposer.state_shapes(**kwargs) == real


def test_config_field_types_are_checked(tmp_path, shipped):
    data = _edit(shipped, lambda d: d["config"].__setitem__("horizon", "12"))
    with pytest.raises(ValueError, match="SIGPConfig.horizon: expected an integer"):
        load_planner(_write(tmp_path, data))
    data = _edit(shipped, lambda d: d["config"].__setitem__("robot_speeds", [0.5, "fast"]))
    with pytest.raises(ValueError, match="SIGPConfig.robot_speeds"):
        load_planner(_write(tmp_path, data, "e.pt"))


def test_unreadable_files_name_the_file_and_never_advise_unpickling(tmp_path, shipped):
    good = _write(tmp_path, shipped, "good.pt")
    raw = good.read_bytes()
    cases = {"truncated.pt": raw[: len(raw) // 2], "random.pt": os.urandom(4096), "text.pt": b"frame ped x y\n"}
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(ValueError) as err:
            read_checkpoint(p)
        msg = str(err.value)
        assert str(p) in msg and "weights_only" not in msg and "\n" not in msg
    scripted = tmp_path / "planner.pt"
    torch.jit.save(export_torchscript(SIGPPlanner()), str(scripted))
    with pytest.raises(ValueError, match="exported TorchScript planner") as err:
        read_checkpoint(scripted)
    assert "weights_only" not in str(err.value)
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_checkpoint(tmp_path / "absent.pt")


def test_round_trip_of_a_valid_checkpoint(tmp_path):
    planner = load_planner(None)
    p = save_planner(planner, tmp_path / "again.pt")
    again = load_planner(p)
    for (k, a), (_, b) in zip(planner.state_dict().items(), again.state_dict().items()):
        assert torch.equal(a, b), k


SHIPPED = ["default", "eth", "eth_ucy_all", "hotel", "sim_crowdnav_pp", "univ", "zara1", "zara2"]


def test_shipped_checkpoints_load_by_name_and_a_file_here_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = Path(__file__).resolve().parents[1] / "checkpoints"
    assert shipped_checkpoint_names() == SHIPPED
    assert checkpoint_path("sim_crowdnav_pp").resolve() == (folder / "sim_crowdnav_pp.pt").resolve()
    assert checkpoint_path("zara1").resolve() == (folder / "zara1.pt").resolve()
    planner = load_planner("zara1")
    ref = load_planner(folder / "zara1.pt")
    assert all(torch.equal(a, b) for a, b in zip(planner.state_dict().values(), ref.state_dict().values()))
    assert navigation_settings(read_checkpoint("sim_crowdnav_pp")) == {"max_collision_prob": 0.1}  # (README)
    (tmp_path / "univ").mkdir()  # a folder of that name (a dataset's) is not a checkpoint: the shipped one
    assert checkpoint_path("univ").resolve() == (folder / "univ.pt").resolve()
    (tmp_path / "zara1").write_bytes(b"mine")  # a file of that name here is the user's
    assert checkpoint_path("zara1") == Path("zara1")
    with pytest.raises(ValueError, match="zara1"):
        read_checkpoint("zara1")
    for other in ("zara1.pt", "sub/zara1", "./hotel", "nosuch"):  # not bare names of shipped ones: as given
        assert checkpoint_path(other) == Path(other)
    with pytest.raises(FileNotFoundError, match="no such file .*the shipped ones, by name: .*sim_crowdnav_pp"):
        read_checkpoint("nosuch")
    with pytest.raises(FileNotFoundError, match="hotel: no such file"):
        read_checkpoint("./hotel")
    with pytest.raises(ValueError, match="'hotel' is a shipped checkpoint's name; pass out="):
        save_navigation_settings("hotel", max_collision_prob=0.2)
    copy_path = save_navigation_settings("hotel", tmp_path / "hotel_tuned.pt", max_collision_prob=0.2)
    assert navigation_settings(read_checkpoint(copy_path)) == {"max_collision_prob": 0.2}
    assert navigation_settings(read_checkpoint("hotel")) == {"max_collision_prob": 0.3}  # the shipped one unchanged
