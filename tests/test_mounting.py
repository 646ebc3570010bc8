"""`jboom.design_mounting` against an independent evaluation: the frame by scipy's DOP853
(`jboom.reference.frame`), eq. (3), the cylinder length and its rate written out in NumPy, and a
brute-force grid search over (a1, a2), zoomed in around its best feasible point."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom._problems import mounting
from jboom.reference.frame import A0, AT
from jboom.reference.frame import _mean as mean
from jboom.reference.frame import continuous_extremes as extremes
from jboom.reference.frame import solve_frame_ivp as dense

SPACE = jboom.SplineSpace(n_control=10)
RELATIVE = 1e-4  # the optimum's objective against the grid search's


def _motion(T=1.0):
    return SPACE.motion(
        SPACE.free_part(SPACE.initial_coefficients(A0, AT)), jboom.Manoeuvre(A0, AT, T)
    )


class Reference:
    """The objectives and limits of a mounting, from the DOP853 solution of the motion: the
    samples of a 20001-point grid, RMS by 10-point Gauss-Legendre, psi's extremes by brentq."""

    def __init__(self, motion, c=5e5):
        d = dense(motion, c, "zero")
        T = d.T
        t = np.linspace(0.0, T, 20001)
        x, w = np.polynomial.legendre.leggauss(10)
        edges = np.linspace(0.0, T, 1601)
        tq = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
        self.weights = (0.5 * np.diff(edges)[:, None] * w).ravel() / T
        self.psi, self.psi_dot = d.psi(t), d.alpha(t, 1) - d.phi_dot(t)
        self.torque = d.torque(t)
        self.psi_q, self.torque_q = d.psi(tq), d.torque(tq)
        psi_low, psi_high = extremes(d.psi, lambda s: d.alpha(s, 1) - d.phi_dot(s), T)
        self.psi_range = np.array([psi_low, psi_high])
        self.power = extremes(lambda s: d.torque(s) * (d.alpha(s, 1) - d.phi_dot(s)), None, T)
        self.check = mean(lambda s: d.torque(s) ** 2, T)

    @staticmethod
    def _length(a1, a2, psi):
        return np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(psi))

    def evaluate(self, a1, a2):
        """(peak |F1|, RMS F1, peak |L'|, L_min, L_max) at mounts of any (equal) shape."""
        a1, a2 = (np.asarray(a, dtype=float)[..., None] for a in (a1, a2))
        force = self.torque * self._length(a1, a2, self.psi) / (a1 * a2 * np.sin(self.psi))
        speed = a1 * a2 * np.sin(self.psi) * self.psi_dot / self._length(a1, a2, self.psi)
        force_q = self.torque_q * self._length(a1, a2, self.psi_q) / (a1 * a2 * np.sin(self.psi_q))
        lengths = self._length(a1, a2, self.psi_range)
        return (
            np.max(np.abs(force), axis=-1),
            np.sqrt(np.sum(self.weights * force_q**2, axis=-1)),
            np.max(np.abs(speed), axis=-1),
            lengths[..., 0],
            lengths[..., 1],
        )


def _feasible(values, limits, slack=0.0):
    _, _, speed, l_min, l_max = values
    ok = np.ones_like(l_min, dtype=bool)
    if "min_length" in limits:
        ok &= l_min >= limits["min_length"] * (1 - slack)
    if "max_length" in limits:
        ok &= l_max <= limits["max_length"] * (1 + slack)
    if limits.get("max_stroke_ratio", 2.0) is not None:
        ok &= l_max / l_min <= limits.get("max_stroke_ratio", 2.0) * (1 + slack)
    if "max_stroke_speed" in limits:
        ok &= speed <= limits["max_stroke_speed"] * (1 + slack)
    return ok


def _robust(references, combine):
    """An evaluation of the sample of `references`: the objectives combined by `combine`, the
    peak stroke speed and the lengths the worst over the sample."""

    class Robust:
        @staticmethod
        def evaluate(a1, a2):
            each = [r.evaluate(a1, a2) for r in references]
            return (
                *(combine([e[i] for e in each], axis=0) for i in range(3)),
                np.min([e[3] for e in each], axis=0),
                np.max([e[4] for e in each], axis=0),
            )

    return Robust()


def _grid_search(reference, objective, limits, n=41, levels=5):
    """The least objective over feasible mounts of a log-spaced grid over the bounds, zoomed
    around its best point ten times per level."""
    index = {"peak": 0, "rms": 1, "speed": 2}[objective]
    box = np.log([limits.get("a1_bounds", (0.2, 2.0)), limits.get("a2_bounds", (0.2, 2.0))])
    lo, hi = box[:, 0].copy(), box[:, 1].copy()
    best = (np.inf, None)
    for _ in range(levels):
        x1, x2 = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
        a1, a2 = np.exp(x1.ravel()), np.exp(x2.ravel())
        values = [
            np.concatenate(parts)
            for parts in zip(
                *(
                    reference.evaluate(a1[i : i + 64], a2[i : i + 64])
                    for i in range(0, a1.size, 64)
                ),
                strict=True,
            )
        ]
        score = np.where(_feasible(values, limits), values[index], np.inf)
        i = int(np.argmin(score))
        if score[i] < best[0]:
            best = (score[i], (a1[i], a2[i]))
        centre = np.log(best[1])
        half = 2 * (hi - lo) / (n - 1)
        lo, hi = np.maximum(centre - half, box[:, 0]), np.minimum(centre + half, box[:, 1])
    return best


@pytest.fixture(scope="module")
def reference():
    return Reference(_motion())


CASES = {
    # two length limits active at a vertex
    "peak-lengths": ("peak", {"min_length": 0.7, "max_length": 1.2}),
    # the longest length active, the shape free along it
    "rms-max-length": ("rms", {"max_length": 1.2}),
    # the stroke speed limit and the stroke ratio against the force
    "peak-speed": ("peak", {"max_stroke_speed": 2.0, "max_stroke_ratio": 1.6}),
    # bounds only
    "speed-bounds": ("speed", {"min_length": 0.8, "a1_bounds": (0.3, 1.0)}),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_optimum_matches_a_grid_search(reference, case):
    objective, limits = CASES[case]
    design = jboom.design_mounting(motion=_motion(), objective=objective, **limits)
    assert design.converged
    index = {"peak": 0, "rms": 1, "speed": 2}[objective]
    values = reference.evaluate(design.a1, design.a2)
    assert _feasible(values, limits, slack=1e-8)
    best, _ = _grid_search(reference, objective, limits)
    assert values[index] == pytest.approx(best, rel=RELATIVE)
    assert design.objective_value == pytest.approx(values[index], rel=1e-6)
    # the reported values are the independent ones at the design
    for got, expected in zip(
        (design.peak_force, design.rms_force, design.peak_stroke_speed), values[:3], strict=True
    ):
        assert got == pytest.approx(expected, rel=1e-6)
    assert design.cylinder_length_min == pytest.approx(values[3], rel=1e-9)
    assert design.cylinder_length_max == pytest.approx(values[4], rel=1e-9)
    if case != "speed-bounds":
        assert set(design.active_constraints) - {"a1_min", "a1_max", "a2_min", "a2_max"}
    for report in design.constraints:
        assert report.margin >= -1e-8 * max(1.0, abs(report.limit))
        assert report.active == (report.margin <= 1e-5 * max(1.0, abs(report.limit)))


@pytest.mark.slow
@pytest.mark.parametrize(
    "case,names,rel",
    [
        # a sampled maximum's gradient is first order in the samples' spacing
        ("peak-lengths", ("min_length", "max_length"), 3e-3),
        ("rms-max-length", ("max_length",), 1e-5),
    ],
)
def test_the_multipliers_are_the_objectives_sensitivities(case, names, rel):
    """d(optimal objective)/d(limit) by central differences of re-solved designs."""
    objective, limits = CASES[case]
    design = jboom.design_mounting(motion=_motion(), objective=objective, **limits)
    reports = {r.name: r for r in design.constraints}
    h = 1e-4
    for name in names:
        values = [
            jboom.design_mounting(
                motion=_motion(), objective=objective, **{**limits, name: limits[name] + step}
            ).objective_value
            for step in (h, -h)
        ]
        slope = (values[0] - values[1]) / (2 * h)
        assert reports[name].multiplier == pytest.approx(slope, rel=rel)


@pytest.mark.slow
def test_the_power_does_not_depend_on_the_mounts(reference):
    """F1 L' = M psi' (virtual work): the same peak power for every mounting, the peak of
    |M psi'| of the reference."""
    motion = _motion()
    first = jboom.design_mounting(motion=motion, objective="peak")
    second = jboom.design_mounting(motion=motion, objective="speed", min_length=0.8)
    assert (first.a1, first.a2) != pytest.approx((second.a1, second.a2), rel=1e-2)
    expected = max(-reference.power[0], reference.power[1])
    assert first.peak_power == pytest.approx(expected, rel=1e-6)
    assert second.peak_power == pytest.approx(expected, rel=1e-6)


def _data(n=50):
    """Design data of a made-up motion in two rows (as of two stiffnesses): psi, psi' and M
    as smooth functions of time."""
    s = np.linspace(0.0, 1.0, n)
    wobble = np.stack([np.zeros(n), 0.01 * np.sin(40 * s)])
    return mounting._Data(
        params=jboom.BoomParameters(),
        psi=jnp.asarray(0.8 + 0.6 * s**2 * (3 - 2 * s) + wobble),
        psi_dot=jnp.asarray(3.6 * s * (1 - s) + 40 * wobble),
        torque=jnp.asarray(np.broadcast_to(3e4 + 2e4 * np.sin(5 * s), (2, n))),
        weight=jnp.full((2, n), 1.0 / n),
        cos_min=jnp.asarray(math.cos(1.4)),
        cos_max=jnp.asarray(math.cos(0.8)),
    )


def test_force_times_stroke_speed_is_torque_times_psi_rate():
    data = _data()
    for a in ((0.5, 1.0), (1.3, 0.4)):
        force, speed, l_min, l_max = mounting._geometry(data, jnp.asarray(a))
        psi = np.asarray(data.psi)
        length = np.sqrt(a[0] ** 2 + a[1] ** 2 - 2 * a[0] * a[1] * np.cos(psi))
        expected_speed = a[0] * a[1] * np.sin(psi) * np.asarray(data.psi_dot) / length
        np.testing.assert_allclose(speed, expected_speed, rtol=1e-12)
        np.testing.assert_allclose(force * speed, data.torque * data.psi_dot, rtol=1e-12)
        ends = np.sqrt(a[0] ** 2 + a[1] ** 2 - 2 * a[0] * a[1] * np.cos([0.8, 1.4]))
        np.testing.assert_allclose([l_min, l_max], ends, rtol=1e-12)  # the data's psi range


@pytest.mark.parametrize("robust", mounting.ROBUST)
@pytest.mark.parametrize("objective", mounting.OBJECTIVES)
def test_objective_gradients_match_finite_differences(objective, robust):
    data = _data()
    beta = {"peak": 1e-3, "rms": 1e-3, "speed": 50.0}[objective]

    def f(a):
        return mounting._objective(objective, robust, data, a, beta)

    a = np.array([0.7, 0.9])
    grad = np.asarray(jax.grad(f)(jnp.asarray(a)))
    eps = 1e-6
    for k in range(2):
        step = np.zeros(2)
        step[k] = eps
        fd = (float(f(jnp.asarray(a + step))) - float(f(jnp.asarray(a - step)))) / (2 * eps)
        assert grad[k] == pytest.approx(fd, rel=1e-6)


def test_smooth_max_bound():
    values = jnp.asarray([1.0, -3.0, 2.5, 2.9])
    beta = 7.0
    smooth = float(mounting._smooth_max(values, beta))
    assert 3.0 <= smooth <= 3.0 + math.log(8) / beta


BAD = [
    ({"a1_bounds": (1.0, 0.5)}, "a1_bounds: LO=1 m must be below HI=0.5 m"),
    ({"a2_bounds": (0.5, 0.5)}, "a2_bounds: LO=0.5 m must be below HI=0.5 m"),
    ({"a1_bounds": (-0.1, 0.5)}, "LO > 0"),
    ({"max_stroke_ratio": 1.0}, "max_stroke_ratio must exceed 1, got 1"),
    ({"max_stroke_ratio": 0.5}, "max_stroke_ratio must exceed 1"),
    ({"min_length": 1.5, "max_length": 1.0}, "min_length=1.5 m must be below max_length=1 m"),
    ({"max_length": -1.0}, "max_length must be positive"),
    ({"objective": "power"}, "objective must be one of"),
]


@pytest.mark.parametrize("options,message", BAD)
def test_bad_limits_are_parameter_errors(options, message):
    with pytest.raises(jboom.ParameterError, match=message):
        jboom.design_mounting(motion=_motion(), **options)


@pytest.mark.slow
def test_limits_no_mounting_meets_name_the_reachable_lengths():
    with pytest.raises(jboom.GeometryError, match=r"no mounting within .* reach L_min in"):
        jboom.design_mounting(motion=_motion(), min_length=3.0, max_length=3.2)


@pytest.mark.slow
def test_a_singular_motion_is_a_geometry_error():
    space = jboom.SplineSpace(n_control=8)
    manoeuvre = jboom.Manoeuvre(A0, math.radians(185.0), 2.0)
    motion = space.motion(
        space.free_part(space.initial_coefficients(A0, math.radians(185.0))), manoeuvre
    )
    with pytest.raises(jboom.GeometryError, match="eq. \\(3\\) is singular along this motion"):
        jboom.design_mounting(motion=motion)
    with pytest.raises(jboom.GeometryError, match="below min_sin_psi=0.9"):
        jboom.design_mounting(motion=_motion(), min_sin_psi=0.9)


STIFFNESS = (2.5e5, 1e6)


@pytest.mark.slow
@pytest.mark.parametrize("robust,combine", [("mean", np.mean), ("max", np.max)])
def test_a_robust_design_matches_a_grid_search(robust, combine):
    """Over a stiffness sample: the mean or the largest RMS rod force, with the longest
    length limited (the stroke speed's worst case over the sample is the third value)."""
    limits = {"max_length": 1.2}
    motion = _motion()
    design = jboom.design_mounting(
        motion=motion, objective="rms", stiffness=STIFFNESS, robust=robust, **limits
    )
    assert design.converged and design.robust == robust
    reference = _robust([Reference(motion, c) for c in STIFFNESS], combine)
    values = reference.evaluate(design.a1, design.a2)
    assert _feasible(values, limits, slack=1e-8)
    best, _ = _grid_search(reference, "rms", limits)
    assert values[1] == pytest.approx(best, rel=RELATIVE)
    assert design.objective_value == pytest.approx(values[1], rel=1e-6)
    assert design.per_stiffness["stiffness"] == STIFFNESS


def test_a_bad_stiffness_sample_is_a_parameter_error():
    with pytest.raises(jboom.ParameterError, match="stiffness must be one or more positive"):
        jboom.design_mounting(motion=_motion(), stiffness=[5e5, -1.0])
    with pytest.raises(jboom.ParameterError, match="robust must be one of"):
        jboom.design_mounting(motion=_motion(), stiffness=[5e5], robust="median")
