"""Pictures of focal windows for ``sigp evaluate --plot DIR`` (matplotlib)."""
from collections import OrderedDict
from pathlib import Path
from typing import Any, Dict, List, Sequence

import torch

from .focal import choose_ego, collate_focal, constant_velocity, with_dummy_slot
from .learn import crowd_posterior, intent_ranking, joint_terms, split_ego
from .planner import SIGPPlanner


@torch.no_grad()
def plot_windows(windows: Sequence[Any], planner: SIGPPlanner, obs_len: int, out_dir: str, *,
                 count: int = 4, top: int = 20) -> List[Path]:
    """Pictures of a few windows (the most crowded of each scene first):
    observed histories, the focal agent's truth, its top predicted bases
    (opacity ~ posterior), constant velocity and the ego. Returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_scene: Dict[str, List[int]] = OrderedDict()
    for i, w in enumerate(windows):
        by_scene.setdefault(w.scene, []).append(i)
    picks: List[int] = []
    rank = 0
    while len(picks) < count and any(len(v) > rank for v in by_scene.values()):
        for sc, idx in by_scene.items():
            if len(picks) >= count:
                break
            busy = sorted(idx, key=lambda j: (-int(windows[j].complete.sum()), j))
            if len(busy) > rank * 7:
                picks.append(busy[rank * 7])
        rank += 1
    files: List[Path] = []
    num_flex = planner.raw_ped_flex.shape[0]
    for j in picks:
        w = windows[j]
        batch = collate_focal([w])
        cfg = planner.config
        positions = batch["positions"].to(cfg.torch_dtype)
        ego_index, has_ego = choose_ego(batch["complete"], batch["agent_mask"])
        pos, msk, am = with_dummy_slot(positions, batch["mask"], batch["agent_mask"])
        ego, crowd, cmask, _ = split_ego(pos, msk, am, ego_index)
        m_r = min(cfg.robot_history, obs_len)
        terms = joint_terms(planner, ego[:, obs_len - m_r:obs_len], ego[:, -1], crowd[:, :, :obs_len],
                            cmask[:, :, :obs_len], has_robot=has_ego)
        lp, mu = intent_ranking(crowd_posterior(terms)[0, 0], terms.peds.mean[0, 0], num_flex)
        order = torch.argsort(lp, descending=True)[:top]
        prob = torch.softmax(lp, -1)
        fig, ax = plt.subplots(figsize=(6, 6))
        p = w.positions.numpy()
        mk = w.mask.numpy()
        for a in range(1, w.num_agents):
            sel = mk[a, :obs_len]
            if sel.any():
                ax.plot(p[a, :obs_len][sel, 0], p[a, :obs_len][sel, 1], "-", color="0.7", lw=1)
                ax.plot(p[a, :obs_len][sel, 0][-1:], p[a, :obs_len][sel, 1][-1:], "o", color="0.7", ms=3)
        if bool(has_ego[0]):
            e = int(ego_index[0])
            ax.plot(p[e, :obs_len, 0], p[e, :obs_len, 1], "k-", lw=1.5, label="ego history")
            ax.plot(p[e, obs_len - 1:, 0], p[e, obs_len - 1:, 1], "k--", lw=1.2, label="ego future (goal known)")
        for r, i in enumerate(order.tolist()):
            m = mu[i].numpy()
            ax.plot(m[:, 0], m[:, 1], "-", color="tab:red", lw=1.0 + (1.0 if r == 0 else 0.0),
                    alpha=float(min(1.0, 0.15 + 3.0 * float(prob[i]))), label="sIGP bases" if r == 0 else None)
        cv = constant_velocity(w.positions[0, :obs_len].double(), w.pred_len).numpy()
        ax.plot(cv[:, 0], cv[:, 1], ":", color="tab:orange", lw=1.5, label="constant velocity")
        ax.plot(p[0, :obs_len, 0], p[0, :obs_len, 1], "-", color="tab:blue", lw=2, label="observed")
        ax.plot(p[0, obs_len - 1:, 0], p[0, obs_len - 1:, 1], "-", color="tab:green", lw=2, label="truth")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{w.scene} ({Path(w.path).stem}) frame {w.start_frame}, ped {int(w.ped_ids[0])}")
        ax.legend(fontsize=7, loc="best")
        f = out / f"{w.scene}_{w.start_frame}_{int(w.ped_ids[0])}.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(f)
    return files
