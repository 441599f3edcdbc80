"""SIGPPlanner end to end: batching, configuration variants, the crossing scene."""
import dataclasses
import itertools

import numpy as np
import pytest
import torch

import sigp_torch
from sigp_torch import SIGPConfig, SIGPPlanner

F64 = torch.float64


def random_scene(rng, n, m=8, dt=0.4):
    """Robot (2-step history) heading for a goal, ``n`` walkers around its path."""
    start = rng.uniform(-1, 1, 2)
    heading = rng.uniform(0, 2 * np.pi)
    v_r = rng.uniform(0.3, 1.0) * np.array([np.cos(heading), np.sin(heading)])
    rh = np.stack((start - v_r * dt, start))
    rg = start + rng.uniform(3, 8) * np.array([np.cos(heading), np.sin(heading)])
    t = (np.arange(m) - (m - 1)) * dt
    p0 = start + rng.uniform(-4, 4, (n, 2))
    vel = rng.normal(0, 0.8, (n, 2))
    ph = p0[:, None, :] + vel[:, None, :] * t[None, :, None] + rng.normal(0, 0.03, (n, m, 2))
    return rh, rg, ph


def same_plan(batch_out, b, single, n_b):
    assert torch.allclose(batch_out.velocity[b], single.velocity, rtol=1e-9, atol=1e-10)
    assert torch.allclose(batch_out.robot_mean[b], single.robot_mean, rtol=1e-9, atol=1e-10)
    assert torch.allclose(batch_out.robot_var[b], single.robot_var, rtol=1e-9, atol=1e-10)
    assert int(batch_out.robot_basis[b]) == int(single.robot_basis)
    assert batch_out.ped_bases[b, :n_b].tolist() == single.ped_bases.tolist()
    assert (batch_out.ped_bases[b, n_b:] == -1).all()  # padding
    assert torch.allclose(batch_out.score[b], single.score, rtol=1e-9, atol=1e-9)
    assert torch.allclose(batch_out.log_normaliser[b], single.log_normaliser, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("changes", [
    dict(),
    dict(pointwise_method="exact"),
    dict(selection="full"),
    dict(overlap="small-radius"),
    dict(overlap="paper-joint"),
    dict(overlap_substeps=3, interaction_weight=1.0),
])
def test_plan_batch_equals_per_scene_plans(rng, changes):
    planner = SIGPPlanner(SIGPConfig(dtype="float64", **changes))
    sizes = [3, 1, 0, 2]
    n_max, m = max(sizes), 8
    scenes = [random_scene(rng, n) for n in sizes]
    rh = torch.tensor(np.stack([s[0] for s in scenes]))
    rg = torch.tensor(np.stack([s[1] for s in scenes]))
    ph = torch.full((len(sizes), n_max, m, 2), float("nan"), dtype=F64)  # padding holds garbage
    pm = torch.zeros(len(sizes), n_max, m, dtype=torch.bool)
    am = torch.zeros(len(sizes), n_max, dtype=torch.bool)
    for b, (s, n) in enumerate(zip(scenes, sizes)):
        ph[b, :n] = torch.tensor(s[2])
        pm[b, :n] = torch.tensor(rng.random((n, m)) < 0.8)
        pm[b, :n, -1] = True
        am[b, :n] = True
    pm[~am] = True  # the agent mask alone must exclude the padding
    out = planner.plan_batch(rh, rg, ph, pm, agent_mask=am)
    assert out.velocity.shape == (len(sizes), 2) and out.ped_bases.shape == (len(sizes), n_max)
    methods = []
    for b, n in enumerate(sizes):
        single = planner.plan(rh[b], rg[b], ph[b, :n], pm[b, :n])
        same_plan(out, b, single, n)
        methods.append(single.method)
    assert out.method == ",".join(sorted(set(methods)))


def test_all_masked_pedestrian_equals_scene_without_it(rng):
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    rh, rg, ph = random_scene(rng, 3)
    pm = np.ones((3, 8), bool)
    pm[1] = False
    ph[1] = np.nan
    a = planner.plan(rh, rg, ph, torch.tensor(pm))
    b = planner.plan(rh, rg, ph[[0, 2]])
    assert a.ped_bases[1] == -1
    assert a.ped_bases[[0, 2]].tolist() == b.ped_bases.tolist()
    assert torch.allclose(a.velocity, b.velocity, rtol=1e-9, atol=1e-12)
    assert torch.allclose(a.score, b.score, rtol=1e-9, atol=1e-12)
    assert torch.allclose(a.log_normaliser, b.log_normaliser, rtol=1e-9, atol=1e-12)


def check_plan(out, cfg, n):
    for name in ("velocity", "robot_mean", "robot_var", "score", "log_normaliser"):
        assert torch.isfinite(getattr(out, name)).all(), name
    assert out.velocity.shape == (2,) and out.robot_mean.shape == (cfg.horizon, 2)
    assert float(out.velocity.norm()) <= cfg.max_speed * (1 + 1e-6)
    assert 0 <= int(out.robot_basis) < cfg.num_robot_bases + cfg.num_fallback_bases
    assert out.ped_bases.shape == (n,)
    assert ((out.ped_bases >= -1) & (out.ped_bases < cfg.num_ped_bases)).all()


@pytest.mark.parametrize("changes, method", [
    (dict(selection="sampled"), "sampled"),
    (dict(selection="sampled", num_samples=7, seed=3), "sampled"),
    (dict(selection="full"), "exact-enumeration"),
    (dict(selection="full", max_enumeration=10), "coordinate-ascent"),
    (dict(overlap="paper-joint"), "star"),
    (dict(overlap="small-radius"), "star"),
    (dict(pointwise_method="exact"), "star"),
    (dict(dtype="float64"), "star"),
    (dict(overlap_substeps=3), "star"),
    (dict(interaction_weight=1.0), "star"),
])
def test_replaced_config_gives_working_planner(rng, changes, method):
    cfg = dataclasses.replace(SIGPConfig(), **changes)
    planner = SIGPPlanner(cfg)
    rh, rg, ph = random_scene(rng, 1)
    out = planner.plan(rh, rg, ph)
    check_plan(out, cfg, 1)
    assert out.method == method
    # SIGPPlanner.replace keeps the learned parameters and applies the change
    other = SIGPPlanner(SIGPConfig()).replace(**changes)
    assert other.config == cfg
    check_plan(other.plan(rh, rg, ph), cfg, 1)


def test_full_selection_matches_enumeration_of_the_planners_own_terms(rng):
    # "full" on a small scene is exact enumeration over L * K^n joint bases
    # with pedestrian-pedestrian terms; check it against brute force built
    # from the planner's public parts, and that it is never below star.
    # Objective (SIGPConfig.interaction_weight = beta):
    # log w_l + sum_i [log w_{k_i} + beta log Lambda_{l k_i}] + beta log Lambda_{k_0 k_1}.
    cfg = SIGPConfig(dtype="float64", selection="full", robot_laterals=(-1.0, 0.0, 1.0),
                     robot_speeds=(0.5, 1.0), robot_flex_scales=(0.5,), ped_intents=((1.0, 0.0), (1.0, 0.5)),
                     ped_flex_scales=(0.3, 1.0), safety_horizon=0.0)  # the constraint: test_feasibility.py
    planner = SIGPPlanner(cfg)
    rh, rg, ph = random_scene(rng, 2)
    ph[1] = np.array(rh[-1]) + 0.5 + (ph[1] - ph[1, -1])  # a pedestrian right next to the robot
    out = planner.plan(rh, rg, ph)
    assert out.method == "exact-enumeration"
    with torch.no_grad():
        rb = planner.robot_bases(torch.tensor(rh)[None], torch.tensor(rg)[None])
        pb = planner.pedestrian_bases(torch.tensor(ph)[None], torch.ones(1, 2, 8, dtype=torch.bool))
        lam = planner.log_lambda(rb, pb)[0].numpy()
        lpp = planner.log_lambda_peds(pb)[0].numpy()
        lw_r, lw_p = rb.log_w[0].numpy(), pb.log_w[0].numpy()
    assert (lam < -1e-3).any() and (lpp < -1e-3).any()  # the interaction terms are live

    beta = cfg.interaction_weight

    def full(l, k):
        return lw_r[l] + sum(lw_p[i, k[i]] + beta * lam[l, i, k[i]] for i in range(2)) + beta * lpp[0, k[0], 1, k[1]]

    best = max(full(l, k) for l in range(lw_r.shape[0]) for k in itertools.product(range(lw_p.shape[1]), repeat=2))
    # (far pedestrians make exact ties between flexibility scales: compare scores)
    assert abs(float(out.score) - best) < 1e-9
    assert abs(full(int(out.robot_basis), out.ped_bases.tolist()) - best) < 1e-9
    star = planner.replace(selection="star").plan(rh, rg, ph)
    assert float(out.score) >= full(int(star.robot_basis), star.ped_bases.tolist()) - 1e-12


def crossing(overlap):
    """Robot at (-3, 0) moving +x at 1 m/s towards (6, 0); a person at (0, -3)
    moving +y at 1 m/s: going straight at full speed meets the person at the
    origin at t = 3 s."""
    dt = 0.4
    planner = SIGPPlanner(SIGPConfig(dtype="float64", overlap=overlap))
    rh = torch.tensor([[-3.4, 0.0], [-3.0, 0.0]], dtype=F64)
    rg = torch.tensor([6.0, 0.0], dtype=F64)
    t = torch.arange(-7, 1, dtype=F64) * dt
    ph = torch.stack((0 * t, -3.0 + t), -1)[None]
    out = planner.plan(rh, rg, ph)
    tf = torch.arange(1, planner.config.horizon + 1, dtype=F64) * dt
    person_future = torch.stack((0 * tf, -3.0 + tf), -1)
    return out, float((out.robot_mean - person_future).norm(dim=-1).min()), planner.config.contact_distance


def test_crossing_scene_planner_pointwise_keeps_clear():
    out, min_dist, contact = crossing("pointwise")
    # clear of the person's path by more than the contact distance; with the robot's bases
    # re-timed and position-only (robot_retime 2, robot_history 1) it swerves at 0.75 m/s and
    # passes 1.12 m away where it used to slow to 0.5 m/s and pass 1.33 m away
    assert min_dist > contact + 0.25
    assert float(out.velocity.norm()) > 0.2  # does not freeze either


def test_crossing_scene_planner_paper_joint_goes_through():
    # SIGP.md sections 4 and 9: with the whole-trajectory formula the colliding
    # plan is not penalised; the planned path passes within contact distance
    # of the person's constant-velocity path. (The paper's formula's behaviour.)
    _, min_dist, contact = crossing("paper-joint")
    assert min_dist < contact


@pytest.mark.parametrize("field, value, read", [
    ("ped_noise_scale", 0.05, lambda p: [float(p.crowd.kernel.noise_scale())]),
    ("ped_acceleration", 0.3, lambda p: [float(p.crowd.kernel.acceleration())]),
    ("ped_flex_scales", (0.2, 0.5), lambda p: p.ped_flex().tolist()),
    ("robot_flex_scales", (0.2,), lambda p: p.robot_flex().tolist()),
])
def test_replace_gives_a_changed_value_field_its_new_value(field, value, read):
    """``replace`` carries the learned parameters over, except those the changed field
    sets: config and model agree (before, the old kernel noise / scales were kept
    under a config that named the new ones)."""
    p = SIGPPlanner(SIGPConfig(dtype="float64"))
    with torch.no_grad():
        for prm in p.parameters():
            prm.add_(0.05)  # every parameter off its initial value, as after training
    q = p.replace(**{field: value})
    want = list(value) if isinstance(value, tuple) else [value]
    assert getattr(q.config, field) == value
    assert read(q) == pytest.approx(want, rel=1e-6)
    # the other learned parameters are carried over unchanged
    from sigp_torch.checkpoint_format import value_keys
    fresh = value_keys([field])
    assert fresh
    for k, v in p.state_dict().items():
        if k not in fresh:
            assert torch.equal(v, q.state_dict()[k]), k
    # a change that sets no parameter keeps every learned one
    r = p.replace(selection="full")
    for k, v in p.state_dict().items():
        assert torch.equal(v, r.state_dict()[k]), k
