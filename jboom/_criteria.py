"""Criteria of a motion. RMS drive torque (eq. 5) in boom-angle mode.

$$M_{ck} = \\Big[\\frac1T \\int_0^T M^2\\,dt\\Big]^{1/2},
\\qquad M = J\\ddot\\alpha + S\\cos\\alpha \\;\\text{(eq. 4)},$$

evaluated by composite Gauss-Legendre quadrature on the spline's knot intervals, on each of
which $\\alpha$ is a polynomial, so the rule converges spectrally (8 points per interval give
round-off accuracy for the paper's cases). Minimising $M_{ck}$ is minimising the functional
(6).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ._dynamics import boom_torque
from ._parameters import BoomParameters
from ._trajectory import BoomMotion

__all__ = ["RMSTorque", "mean_square_torque"]


def mean_square_torque(params: BoomParameters, motion: BoomMotion, order: int = 8):
    """$\\frac1T\\int_0^T M^2\\,dt$ (N$^2$ m$^2$) by Gauss-Legendre quadrature of the spline."""
    _, weights, (alpha, _, alpha_ddot) = motion.on_quadrature(order, max_derivative=2)
    torque = boom_torque(params, alpha, alpha_ddot)
    return jnp.sum(weights * torque**2)


class RMSTorque(eqx.Module):
    """The RMS drive torque (eq. 5), N m. `loss` is its square over $S^2$ (dimensionless, of
    order one), which is what the optimiser minimises (same minimiser, better scaled)."""

    quadrature_order: int = eqx.field(static=True, default=8)

    def __call__(self, params: BoomParameters, motion: BoomMotion):
        return jnp.sqrt(mean_square_torque(params, motion, self.quadrature_order))

    def loss(self, params: BoomParameters, motion: BoomMotion):
        return mean_square_torque(params, motion, self.quadrature_order) / params.static_moment**2

    def from_loss(self, params: BoomParameters, loss):
        """The criterion (N m) from a value of `loss`."""
        return jnp.sqrt(loss) * params.static_moment
