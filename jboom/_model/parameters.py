"""Physical parameters of the boom, the support frame and the cylinder (paper, Fig. 1).

All values are SI (kg, m, s, N/m, rad). The defaults are the paper's case.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._validation import concrete_or_none, require

__all__ = ["BoomParameters"]


def _as_float(value):
    return jnp.asarray(value, dtype=float)


def _override(value):
    return None if value is None else _as_float(value)


class BoomParameters(eqx.Module):
    """Parameters of the model (2a), (2b), (3), as a pytree of scalar arrays.

    Every input is an array leaf, so a `BoomParameters` can be differentiated with `jax.grad`
    and batched with `jax.vmap` (for instance over `stiffness`). Invariants are checked once, at
    construction on concrete values (not on tracers).

    **Fields** (symbols of the paper):
    - `boom_mass` $m_1$ (kg), `frame_mass` $m_2$ (kg), `payload_mass` $m$ (kg, at the boom tip);
    - `boom_length` $l_1$, `frame_length` $l_2$ (m);
    - `gravity` $g$ (m/s$^2$); `stiffness` $c$ (N/m), the reduced spring at the frame's far end;
    - `frame_rest_angle` $\\varphi_0$ (rad): the spring is relaxed at $\\varphi = \\varphi_0$;
    - `boom_mount` $a_1$, `frame_mount` $a_2$ (m): cylinder mounting distances from the hinge
      on the boom and on the frame (eq. 3). Defaults: the paper's Fig. 8a, $a_1 = 0.5$, $a_2 = 1$.

    **Derived quantities** (read as attributes; each follows its inputs unless set explicitly):
    - `boom_inertia` $J_1$ and `frame_inertia` $J_2$ (kg m$^2$) about the common hinge; derived
      as $J_1 = m_1 l_1^2/3$, $J_2 = m_2 l_2^2/3$ (the paper's formulas);
    - `frame_gravity_arm` (m): arm of the frame's weight in (2b); the paper writes
      $m_2 g l_2 \\cos\\varphi$, so it is derived as $l_2$ (set $l_2/2$ for a centred mass).

    A derived quantity is computed from the current leaves whenever it is read, so it follows
    them under `jax.grad`, `jax.vmap` and `eqx.tree_at`: replacing `boom_length` changes $J_1$,
    and `jax.grad` with respect to $l_1$ is the total derivative
    $\\partial f/\\partial l_1 + \\partial f/\\partial J_1 \\cdot 2 m_1 l_1/3$. A value given to
    the constructor is an override: it is stored as a leaf of its own and stays fixed when the
    other inputs change; `eqx.tree_at(lambda p: p.boom_inertia, params, value)` replaces it. A
    derived quantity has no leaf (its slot holds `None`): to fix it, build the parameters with
    the value. A batch for `jax.vmap` sets an override in every lane or in none.

    On a cotangent (what `jax.grad` returns for a `BoomParameters`), read the input fields: the
    derived attributes would combine cotangents by the formulas above, which means nothing.
    """

    boom_mass: jnp.ndarray
    frame_mass: jnp.ndarray
    payload_mass: jnp.ndarray
    boom_length: jnp.ndarray
    frame_length: jnp.ndarray
    gravity: jnp.ndarray
    stiffness: jnp.ndarray
    frame_rest_angle: jnp.ndarray
    boom_mount: jnp.ndarray
    frame_mount: jnp.ndarray
    # Explicit overrides of the derived quantities; None = derived from the inputs.
    _boom_inertia: jnp.ndarray | None
    _frame_inertia: jnp.ndarray | None
    _frame_gravity_arm: jnp.ndarray | None

    def __init__(
        self,
        *,
        boom_mass=300.0,
        frame_mass=100.0,
        payload_mass=900.0,
        boom_length=4.0,
        frame_length=2.0,
        gravity=9.81,
        stiffness=5e5,
        frame_rest_angle=0.0,
        boom_inertia=None,
        frame_inertia=None,
        frame_gravity_arm=None,
        boom_mount=0.5,
        frame_mount=1.0,
    ):
        self.boom_mass = _as_float(boom_mass)
        self.frame_mass = _as_float(frame_mass)
        self.payload_mass = _as_float(payload_mass)
        self.boom_length = _as_float(boom_length)
        self.frame_length = _as_float(frame_length)
        self.gravity = _as_float(gravity)
        self.stiffness = _as_float(stiffness)
        self.frame_rest_angle = _as_float(frame_rest_angle)
        self.boom_mount = _as_float(boom_mount)
        self.frame_mount = _as_float(frame_mount)
        self._boom_inertia = _override(boom_inertia)
        self._frame_inertia = _override(frame_inertia)
        self._frame_gravity_arm = _override(frame_gravity_arm)

    def __check_init__(self):
        positive = {
            "boom_mass": "m1 (kg)",
            "frame_mass": "m2 (kg)",
            "boom_length": "l1 (m)",
            "frame_length": "l2 (m)",
            "gravity": "g (m/s^2)",
            "stiffness": "c (N/m)",
            "_boom_inertia": "J1 (kg m^2)",
            "_frame_inertia": "J2 (kg m^2)",
            "boom_mount": "a1 (m)",
            "frame_mount": "a2 (m)",
        }
        for name, symbol in positive.items():
            value = getattr(self, name)
            if value is not None:
                require(
                    f"{name.lstrip('_')} [{symbol}]",
                    value,
                    positive=True,
                    fix="Give a positive physical value.",
                )
        require(
            "payload_mass [m (kg)]", self.payload_mass, non_negative=True, fix="Use 0 for no load."
        )
        require("frame_rest_angle [phi0 (rad)]", self.frame_rest_angle)
        if self._frame_gravity_arm is not None:
            require("frame_gravity_arm (m)", self._frame_gravity_arm, non_negative=True)
        # In NumPy on the concrete values (eager JAX would compile each small operation).
        arm = self.frame_length if self._frame_gravity_arm is None else self._frame_gravity_arm
        values = [
            concrete_or_none(x)
            for x in (self.stiffness, self.frame_length, self.frame_mass, self.gravity, arm)
        ]
        k = w = None
        if all(v is not None for v in values):
            c, l2, m2, g, arm = values
            k, w = c * l2**2, m2 * g * arm
        if k is not None and not np.all(k > w):
            raise ParameterError(
                f"stiffness c={concrete_or_none(self.stiffness)!r} N/m is too soft: the frame's "
                f"angular spring c l2^2 = {k!r} N m/rad must exceed its gravity moment "
                f"m2 g arm = {w!r} N m for a unique, stable static equilibrium. "
                "Raise the stiffness or lower the frame's weight."
            )

    @property
    def boom_inertia(self):
        """$J_1$ (kg m$^2$): the override if one was given, else $m_1 l_1^2/3$."""
        if self._boom_inertia is not None:
            return self._boom_inertia
        return self.boom_mass * self.boom_length**2 / 3

    @property
    def frame_inertia(self):
        """$J_2$ (kg m$^2$): the override if one was given, else $m_2 l_2^2/3$."""
        if self._frame_inertia is not None:
            return self._frame_inertia
        return self.frame_mass * self.frame_length**2 / 3

    @property
    def frame_gravity_arm(self):
        """Arm of the frame's weight in (2b) (m): the override if one was given, else $l_2$."""
        if self._frame_gravity_arm is not None:
            return self._frame_gravity_arm
        return self.frame_length

    # Derived quantities -------------------------------------------------------------------

    @property
    def driven_inertia(self):
        """$J = J_1 + m l_1^2$ (the paper's $J_{np}$), inertia of boom and payload, kg m$^2$."""
        return self.boom_inertia + self.payload_mass * self.boom_length**2

    @property
    def static_moment(self):
        """$S = (m + m_1/2) g l_1$, holding torque of the horizontal boom, N m (paper's
        $M_{cr} = 2S$)."""
        return (self.payload_mass + self.boom_mass / 2) * self.gravity * self.boom_length

    @property
    def frame_spring_stiffness(self):
        """Angular stiffness of the frame about the hinge, $k = c l_2^2$ (N m/rad)."""
        return self.stiffness * self.frame_length**2

    @property
    def frame_gravity_moment(self):
        """$m_2 g \\cdot$ arm, the frame's weight moment amplitude in (2b), N m."""
        return self.frame_mass * self.gravity * self.frame_gravity_arm
