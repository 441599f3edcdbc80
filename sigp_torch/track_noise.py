"""A pedestrian's measurement noise estimated from its own observed track.

The learned kernel has one measurement noise for everybody, fitted on the
training sites' tracks; a site whose annotation is coarser (Grand Central:
0.8 s annotation, far-field pixel noise) is then followed too closely at its
last, noisy positions (README, issue 12). ``track_noise_var`` estimates each
agent's own noise variance from the residual of a least-squares quadratic in
time fitted to its observed history (per coordinate; the residual variance
pooled over both coordinates, ``RSS / (2 (k - 3))`` for ``k`` observed steps).
``CrowdModelConfig.ped_track_noise`` (weight ``w``) adds ``w`` times it to the
kernel's noise variance of that agent's observations (``bases``).
"""
import torch

__all__ = ["track_noise_var"]


def track_noise_var(history: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-agent noise variance (m^2) of the observed positions: ``(...)``.

    Args:
        history: ``(..., m, 2)`` positions at equally spaced steps (masked
            entries are ignored, whatever they hold).
        mask: ``(..., m)`` bool, True where observed.

    Returns:
        The residual variance of a quadratic in time least-squares fit to the
        observed steps (both coordinates pooled, ``k - 3`` degrees of freedom
        each); 0 for an agent with 3 or fewer observed steps. No gradient.
    """
    history = torch.where(mask.unsqueeze(-1), history.detach(), torch.zeros_like(history))  # data: no gradient
    dtype = history.dtype
    m = history.shape[-2]
    if m < 4:  # never 4 observed steps
        return torch.zeros(mask.shape[:-1], dtype=dtype, device=history.device)
    u = torch.linspace(-1.0, 1.0, m, dtype=dtype, device=history.device)
    design = torch.stack((torch.ones_like(u), u, u * u), -1)  # shape: (m, 3)
    w = mask.to(dtype)  # shape: (..., m)
    k = w.sum(-1)  # shape: (...)
    enough = k > 3.5  # 4 or more distinct steps: a full-rank fit
    # too few steps: fit all m (zeros; the result is discarded) so that every system is regular
    w = torch.where(enough.unsqueeze(-1), w, torch.ones_like(w))
    # centre on the observed mean (float32 world coordinates can be large)
    centre = history.sum(-2) / k.clamp_min(1.0).unsqueeze(-1)
    y = (history - centre.unsqueeze(-2)) * w.unsqueeze(-1)  # shape: (..., m, 2)
    aw = design * w.unsqueeze(-1)  # shape: (..., m, 3)
    gram = aw.transpose(-1, -2) @ design  # shape: (..., 3, 3)
    coef = torch.linalg.solve(gram, aw.transpose(-1, -2) @ y)  # shape: (..., 3, 2)
    resid = (y - design @ coef) * w.unsqueeze(-1)
    rss = (resid * resid).sum((-1, -2))
    dof = 2.0 * (k - 3.0)
    var = rss / dof.clamp_min(1.0)
    return torch.where(enough, var, torch.zeros_like(var))
