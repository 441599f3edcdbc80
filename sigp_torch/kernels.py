"""Time kernels for per-agent GP trajectory models (one GP per coordinate).

``TimeKernel`` is the sum of

* a constant (position offset), variance ``position_scale^2``,
* a linear-in-time term (velocity), variance ``velocity_scale^2``,
* an integrated-Brownian-motion term (random acceleration),
  ``acceleration * min(s, t)^2 (3 max(s, t) - min(s, t)) / 6``,

i.e. constant velocity plus random acceleration: the prior that reproduces
constant velocity's accuracy on ETH/UCY (SIGP.md section 2). Times are
seconds from the start of the history window (``>= 0``). Observation noise
``noise_scale^2`` is added by the posterior to measured positions only.
All hyperparameters are positive and stored raw behind a softplus.
"""
import torch
from torch import nn

from .numerics import as_dtype, inv_softplus


def time_kernel(s: torch.Tensor, t: torch.Tensor, hyper: torch.Tensor) -> torch.Tensor:
    """The kernel as a plain function: ``s (..., P)``, ``t (..., Q)`` -> ``(..., P, Q)``.

    ``hyper (4,)`` = (position variance, velocity variance, acceleration
    density, noise variance), as returned by ``TimeKernel.hyper()``; the
    noise is not used here.
    """
    ss = s.unsqueeze(-1)
    tt = t.unsqueeze(-2)
    lo = torch.minimum(ss, tt)
    hi = torch.maximum(ss, tt)
    ibm = lo * lo * (3.0 * hi - lo) / 6.0
    h = as_dtype(hyper, s.dtype).unbind(0)  # one call for the three entries
    return h[0] + h[1] * ss * tt + h[2] * ibm


class TimeKernel(nn.Module):
    """Constant + linear + integrated-Brownian-motion kernel on time.

    Args:
        position_scale: prior std of the position at time 0 (m).
        velocity_scale: prior std of the velocity (m/s).
        acceleration: spectral density of the white acceleration (m^2/s^3).
        noise_scale: std of the measurement noise on observed positions (m).
    """

    def __init__(self, position_scale: float = 10.0, velocity_scale: float = 2.0,
                 acceleration: float = 0.1, noise_scale: float = 0.05) -> None:
        super().__init__()
        for name, value in (("position_scale", position_scale), ("velocity_scale", velocity_scale),
                            ("acceleration", acceleration), ("noise_scale", noise_scale)):
            if not value > 0.0:
                raise ValueError(f"TimeKernel: {name} must be > 0, got {value}")
        dt = torch.get_default_dtype()
        self.raw_position_scale = nn.Parameter(inv_softplus(torch.tensor(position_scale, dtype=dt)))
        self.raw_velocity_scale = nn.Parameter(inv_softplus(torch.tensor(velocity_scale, dtype=dt)))
        self.raw_acceleration = nn.Parameter(inv_softplus(torch.tensor(acceleration, dtype=dt)))
        self.raw_noise_scale = nn.Parameter(inv_softplus(torch.tensor(noise_scale, dtype=dt)))

    def position_scale(self) -> torch.Tensor:
        return nn.functional.softplus(self.raw_position_scale)

    def velocity_scale(self) -> torch.Tensor:
        return nn.functional.softplus(self.raw_velocity_scale)

    def acceleration(self) -> torch.Tensor:
        return nn.functional.softplus(self.raw_acceleration)

    def noise_scale(self) -> torch.Tensor:
        """Measurement noise std (m)."""
        return nn.functional.softplus(self.raw_noise_scale)

    def noise_var(self) -> torch.Tensor:
        """Measurement noise variance (m^2)."""
        return self.noise_scale() ** 2

    def hyper(self) -> torch.Tensor:
        """``(4,)``: position variance, velocity variance, acceleration, noise variance."""
        return torch.stack((self.position_scale() ** 2, self.velocity_scale() ** 2, self.acceleration(),
                            self.noise_var()))

    def forward(self, s: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Covariance between times ``s (..., P)`` and ``t (..., Q)``: ``(..., P, Q)``."""
        return time_kernel(s, t, self.hyper())
