"""Independent reference solutions, written without jboom's numerics, that the tests, the
validation and the experiments compare jboom's optima against.

- scipy (`solve_bvp`), boom mode: `solve_rms_torque_bvp`, the Euler-Poisson equation (8) of
  the RMS torque with the rest-to-rest conditions (9); `solve_torque_rate_bvp`, the
  sixth-order equation of the comprehensive criterion; their right-hand sides
  `euler_poisson_fourth_derivative`, `torque_rate_sixth_derivative`, and the paper's constants
  `paper_inertia_and_static_moment`.
- scipy (`solve_ivp`), the frame: `solve_frame_ivp`, DOP853's dense solution of (2b) driven by a
  B-spline motion's torque (the paper's values, any base stiffness), and `frame_reference`,
  its measures under `jboom.measure`'s names, with extremes of the continuous solution
  (`continuous_extremes`, `turning_values`).
- CasADi + IPOPT (the optional extra `compare`): `solve_transcription` and
  `refine_transcription`, cylinder mode by Hermite-Simpson collocation (with a grid-refinement
  study); `CasadiSweep`, the boom-mode B-spline problem of `jboom.solve_batch` (RMS torque and
  residual vibration, or the torque rate) as one NLP solved point after point over the
  stiffness; `frame_equilibrium`, the frame's static angle by Brent's method.

Names load on first use: importing `jboom.reference` imports neither scipy's solvers nor
CasADi, and CasADi is imported only when a CasADi problem is built.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: public name -> module of `jboom.reference` that defines it
_EXPORTS = {
    "RMSTorqueBVPSolution": "bvp",
    "TorqueRateBVPSolution": "bvp",
    "euler_poisson_fourth_derivative": "bvp",
    "paper_inertia_and_static_moment": "bvp",
    "solve_rms_torque_bvp": "bvp",
    "solve_torque_rate_bvp": "bvp",
    "torque_rate_sixth_derivative": "bvp",
    "Refinement": "transcription",
    "TranscriptionResult": "transcription",
    "frame_equilibrium": "transcription",
    "refine_transcription": "transcription",
    "solve_transcription": "transcription",
    "continuous_extremes": "frame",
    "frame_reference": "frame",
    "solve_frame_ivp": "frame",
    "turning_values": "frame",
    "CasadiPoint": "casadi_sweep",
    "CasadiSweep": "casadi_sweep",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())

if TYPE_CHECKING:
    from .bvp import RMSTorqueBVPSolution as RMSTorqueBVPSolution
    from .bvp import TorqueRateBVPSolution as TorqueRateBVPSolution
    from .bvp import euler_poisson_fourth_derivative as euler_poisson_fourth_derivative
    from .bvp import paper_inertia_and_static_moment as paper_inertia_and_static_moment
    from .bvp import solve_rms_torque_bvp as solve_rms_torque_bvp
    from .bvp import solve_torque_rate_bvp as solve_torque_rate_bvp
    from .bvp import torque_rate_sixth_derivative as torque_rate_sixth_derivative
    from .casadi_sweep import CasadiPoint as CasadiPoint
    from .casadi_sweep import CasadiSweep as CasadiSweep
    from .frame import continuous_extremes as continuous_extremes
    from .frame import frame_reference as frame_reference
    from .frame import solve_frame_ivp as solve_frame_ivp
    from .frame import turning_values as turning_values
    from .transcription import Refinement as Refinement
    from .transcription import TranscriptionResult as TranscriptionResult
    from .transcription import frame_equilibrium as frame_equilibrium
    from .transcription import refine_transcription as refine_transcription
    from .transcription import solve_transcription as solve_transcription
