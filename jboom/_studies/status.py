"""The status of each point of a sweep: one code per point, derived from what the batched
solve records (`PointResult.status`, `frame_ok`, `geometry_ok`), and the values that are not
meaningful for a failed point set to NaN.

| code | name | meaning | values set to NaN |
|---|---|---|---|
| 0 | `ok` | converged; frame simulated; eq. (3) regular | none |
| 1 | `max_iterations` | not converged: the iteration cap was reached | none (the last iterate's) |
| 2 | `diverged` | the criterion or its gradient became non-finite | every value |
| 3 | `stalled` | not converged: the line search could no longer decrease the criterion | none (the last iterate's) |
| 4 | `singular_geometry` | eq. (3) is singular along the motion: $\\sin\\psi$ or the cylinder length reaches 0 | the rod forces (and a criterion with a rod-force term) |
| 5 | `frame_failed` | the frame's simulation failed or gave non-finite values | the frame's measures and the drive's peaks |
| 6 | `infeasible` | a constraint is violated at the optimum (constrained problems) | the criterion (the other values are the violating motion's) |

The codes 0 to 3 are those of `jboom.Status`. Where several apply, the first cause wins in
the order `diverged`, `frame_failed`, `singular_geometry`, `infeasible`, then the optimizer's
`max_iterations` or `stalled`. A point is *failed* unless its status is `ok`. Pure NumPy.

For a constrained point (`constrained_status`), the augmented Lagrangian's `max_iterations`
with its violation still above the tolerance is `infeasible`: its outer iterations ran out
without meeting the constraints; `infeasible_reasons` says which are violated and by how much.
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = [
    "PointStatus",
    "constrained_status",
    "failure_counts",
    "infeasible_reasons",
    "mask_failed",
    "point_status",
]


class PointStatus(enum.IntEnum):
    """The status of one point of a sweep (see the module's docstring)."""

    OK = 0
    MAX_ITERATIONS = 1
    DIVERGED = 2
    STALLED = 3
    SINGULAR_GEOMETRY = 4
    FRAME_FAILED = 5
    INFEASIBLE = 6

    @property
    def meaning(self) -> str:
        return _MEANINGS[self]


_MEANINGS = {
    PointStatus.OK: "converged, frame simulated, eq. (3) regular",
    PointStatus.MAX_ITERATIONS: "not converged: iteration cap reached",
    PointStatus.DIVERGED: "the criterion or its gradient became non-finite",
    PointStatus.STALLED: "not converged: the line search stalled",
    PointStatus.SINGULAR_GEOMETRY: "eq. (3) singular: sin(psi) or the cylinder length reaches 0",
    PointStatus.FRAME_FAILED: "the frame simulation failed or was non-finite",
    PointStatus.INFEASIBLE: "a constraint is violated at the optimum",
}

#: the measures of the frame's simulation (and the drive's peaks, sampled at its steps)
_FRAME_FIELDS = (
    "peak_torque",
    "peak_rod_force",
    "rms_rod_force",
    "phi_min",
    "phi_max",
    "phi_deviation_rms",
    "residual_amplitude",
    "psi_min",
    "psi_max",
    "phi",
)
_ROD_FORCE_FIELDS = ("peak_rod_force", "rms_rod_force")
_ROD_FORCE_TERMS = ("peak_rod_force", "rms_rod_force")


def point_status(optimizer_status, frame_ok, geometry_ok, feasible=None) -> np.ndarray:
    """The `PointStatus` code of every point (`int8`, the shape of the inputs).

    **Arguments:**
    - `optimizer_status`: the optimizer's `jboom.Status` per point.
    - `frame_ok`, `geometry_ok`: the flags of `jboom.PointResult`.
    - `feasible`: whether each point satisfies its constraints (`None`: unconstrained).
    """
    status = np.asarray(optimizer_status)
    frame_ok = np.asarray(frame_ok, dtype=bool)
    geometry_ok = np.asarray(geometry_ok, dtype=bool)
    feasible = np.ones_like(frame_ok) if feasible is None else np.asarray(feasible, dtype=bool)
    codes = np.where(np.isin(status, (1, 2, 3)), status, PointStatus.OK)
    codes = np.where(
        feasible, codes, np.where(codes == PointStatus.OK, PointStatus.INFEASIBLE, codes)
    )
    codes = np.where(geometry_ok, codes, PointStatus.SINGULAR_GEOMETRY)
    codes = np.where(frame_ok, codes, PointStatus.FRAME_FAILED)
    codes = np.where(status == PointStatus.DIVERGED, PointStatus.DIVERGED, codes)
    return codes.astype(np.int8)


def constrained_status(fields: dict) -> np.ndarray:
    """The `PointStatus` code of every point from the fields of `jboom.PointResult` (`status`,
    `frame_ok`, `geometry_ok`, `feasible`): `point_status`, where an optimizer's
    `max_iterations` at a point that is not `feasible` counts as `infeasible`."""
    status = np.asarray(fields["status"])
    feasible = np.asarray(fields["feasible"], dtype=bool)
    optimizer = np.where(~feasible & (status == PointStatus.MAX_ITERATIONS), 0, status)
    return point_status(optimizer, fields["frame_ok"], fields["geometry_ok"], feasible)


#: constraint field of `PointResult` -> (what it measures, scale to the stated unit, unit)
_EXCESS = {
    "speed_excess": ("speed", float(np.rad2deg(1.0)), "deg/s"),
    "torque_excess": ("torque", 1.0, "N m"),
    "rod_force_excess": ("rod force", 1.0, "N"),
}


def infeasible_reasons(fields: dict, codes, ctol: float) -> np.ndarray:
    """Per point, why it is `infeasible` (text; empty for the other points): the scaled
    violation where it is above `ctol`, the residual amplitude of the zero-residual
    condition (degrees) and each bound's largest excess (user units), e.g.
    `"scaled violation 0.031 > ctol 1e-09; torque exceeds its bound by 1.2e+03 N m"`."""
    codes = np.asarray(codes)
    out = np.full(codes.shape, "", dtype=object)
    for i in np.flatnonzero(codes == PointStatus.INFEASIBLE):
        parts = []
        scaled = float(fields["constraint_violation"][i])
        if not scaled <= ctol:
            parts.append(f"scaled violation {scaled:.3g} > ctol {ctol:g}")
        residual = float(fields["constraint_residual"][i])
        if np.isfinite(residual) and not scaled <= ctol:
            parts.append(f"residual amplitude {np.rad2deg(residual):.3g} deg")
        for name, (what, scale, unit) in _EXCESS.items():
            excess = float(fields[name][i])
            if excess > 0:
                parts.append(f"{what} exceeds its bound by {excess * scale:.3g} {unit}")
        out[i] = "; ".join(parts)
    return out.astype(str)


def mask_failed(fields: dict, codes, terms=()) -> dict:
    """`fields` (per-point arrays, leading axis = points, as `PointResult`'s) with NaN where a
    point's status makes a value meaningless (the table of the module's docstring); `terms`
    names the criterion's terms (a rod-force term makes the criterion NaN at a singular
    point). Integer and boolean fields are left as they are."""
    codes = np.asarray(codes)
    nan_everywhere = codes == PointStatus.DIVERGED
    frame = nan_everywhere | (codes == PointStatus.FRAME_FAILED)
    rod = frame | (codes == PointStatus.SINGULAR_GEOMETRY)
    criterion = nan_everywhere
    if any(term in _ROD_FORCE_TERMS for term in terms):
        criterion = rod
    criterion = criterion | (codes == PointStatus.INFEASIBLE)
    masks = {"criterion": criterion, **{name: frame for name in _FRAME_FIELDS}}
    masks.update({name: rod for name in _ROD_FORCE_FIELDS})
    out = {}
    for name, value in fields.items():
        value = np.asarray(value)
        mask = masks.get(name, nan_everywhere)
        if value.dtype.kind != "f" or not mask.any():
            out[name] = value
            continue
        mask = mask.reshape(mask.shape + (1,) * (value.ndim - mask.ndim))
        out[name] = np.where(mask, np.nan, value)
    return out


def failure_counts(codes) -> dict[str, int]:
    """`{status name: number of points}` of the failed points (status not `ok`), by code."""
    values, counts = np.unique(np.asarray(codes), return_counts=True)
    return {
        PointStatus(int(v)).name.lower(): int(n)
        for v, n in zip(values, counts, strict=True)
        if v != PointStatus.OK
    }
