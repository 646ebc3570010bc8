"""jboom: optimal luffing motion of a hydraulic crane boom on an elastic base, in JAX.

The public API. Every name is defined in a private module of its own concept and re-exported
here. Names load on first use (PEP 562), so that `jboom --help` and the CLI's start-up do not
pay for JAX and equinox before they are needed.
"""

import importlib
import importlib.metadata
from typing import TYPE_CHECKING

__version__ = importlib.metadata.version("jboom")

#: public name -> private module that defines it
_EXPORTS = {
    "BASELINES": "_baselines",
    "ShapedMotion": "_baselines",
    "baseline_motion": "_baselines",
    "cubic_motion": "_baselines",
    "input_shaped_motion": "_baselines",
    "motion_measures": "_baselines",
    "quintic_motion": "_baselines",
    "RMSTorque": "_criteria",
    "TERMS": "_criteria",
    "TorqueRate": "_criteria",
    "WeightedCriterion": "_criteria",
    "criterion_terms": "_criteria",
    "mean_square_torque": "_criteria",
    "mean_square_torque_rate": "_criteria",
    "residual_amplitude": "_criteria",
    "torque_rate": "_criteria",
    "CylinderResult": "_cylinder",
    "CylinderSimulation": "_cylinder",
    "cylinder_end_angles": "_cylinder",
    "evaluate_cylinder_motion": "_cylinder",
    "held_frame_angle": "_cylinder",
    "optimise_cylinder_motion": "_cylinder",
    "simulate_cylinder": "_cylinder",
    "boom_torque": "_dynamics",
    "check_geometry": "_dynamics",
    "cylinder_length": "_dynamics",
    "frame_acceleration": "_dynamics",
    "frame_energy": "_dynamics",
    "frame_natural_frequency": "_dynamics",
    "holding_torque": "_dynamics",
    "rod_force": "_dynamics",
    "static_frame_angle": "_dynamics",
    "GeometryError": "_errors",
    "JboomError": "_errors",
    "OptimisationError": "_errors",
    "ParameterError": "_errors",
    "SimulationError": "_errors",
    "ConstraintViolation": "_constraints",
    "MotionConstraints": "_constraints",
    "MinimiseResult": "_minimise",
    "MinimiseSettings": "_minimise",
    "Status": "_minimise",
    "minimise": "_minimise",
    "SQPResult": "_sqp",
    "SQPSettings": "_sqp",
    "sqp": "_sqp",
    "OptimisationResult": "_optimise",
    "optimise_motion": "_optimise",
    "solve_constrained_motion": "_optimise",
    "solve_motion": "_optimise",
    "BoomParameters": "_parameters",
    "OpenLoopResponse": "_robust",
    "RobustCriterion": "_robust",
    "open_loop_response": "_robust",
    "FRAME_STARTS": "_simulation",
    "FrameMeasures": "_simulation",
    "Simulation": "_simulation",
    "SimulationSettings": "_simulation",
    "check_simulation": "_simulation",
    "fixed_steps_for": "_simulation",
    "frame_initial_angle": "_simulation",
    "frame_measures": "_simulation",
    "integrate_frame": "_simulation",
    "simulate": "_simulation",
    "FrameSettings": "_sweep",
    "PointResult": "_sweep",
    "broadcast_batch": "_sweep",
    "frame_steps": "_sweep",
    "solve_batch": "_sweep",
    "solve_point": "_sweep",
    "SweepConfig": "_sweep_runner",
    "run_sweep": "_sweep_runner",
    "sweep_config_from_mapping": "_sweep_runner",
    "parse_values": "_grid",
    "load_sweep": "_dataset",
    "END_CONDITIONS": "_trajectory",
    "BoomMotion": "_trajectory",
    "Manoeuvre": "_trajectory",
    "SplineSpace": "_trajectory",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'jboom' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"jboom.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted([*globals(), *_EXPORTS])


if TYPE_CHECKING:
    from ._baselines import BASELINES as BASELINES
    from ._baselines import ShapedMotion as ShapedMotion
    from ._baselines import baseline_motion as baseline_motion
    from ._baselines import cubic_motion as cubic_motion
    from ._baselines import input_shaped_motion as input_shaped_motion
    from ._baselines import motion_measures as motion_measures
    from ._baselines import quintic_motion as quintic_motion
    from ._constraints import ConstraintViolation as ConstraintViolation
    from ._constraints import MotionConstraints as MotionConstraints
    from ._criteria import TERMS as TERMS
    from ._criteria import RMSTorque as RMSTorque
    from ._criteria import TorqueRate as TorqueRate
    from ._criteria import WeightedCriterion as WeightedCriterion
    from ._criteria import criterion_terms as criterion_terms
    from ._criteria import mean_square_torque as mean_square_torque
    from ._criteria import mean_square_torque_rate as mean_square_torque_rate
    from ._criteria import residual_amplitude as residual_amplitude
    from ._criteria import torque_rate as torque_rate
    from ._cylinder import CylinderResult as CylinderResult
    from ._cylinder import CylinderSimulation as CylinderSimulation
    from ._cylinder import cylinder_end_angles as cylinder_end_angles
    from ._cylinder import evaluate_cylinder_motion as evaluate_cylinder_motion
    from ._cylinder import held_frame_angle as held_frame_angle
    from ._cylinder import optimise_cylinder_motion as optimise_cylinder_motion
    from ._cylinder import simulate_cylinder as simulate_cylinder
    from ._dataset import load_sweep as load_sweep
    from ._dynamics import boom_torque as boom_torque
    from ._dynamics import check_geometry as check_geometry
    from ._dynamics import cylinder_length as cylinder_length
    from ._dynamics import frame_acceleration as frame_acceleration
    from ._dynamics import frame_energy as frame_energy
    from ._dynamics import frame_natural_frequency as frame_natural_frequency
    from ._dynamics import holding_torque as holding_torque
    from ._dynamics import rod_force as rod_force
    from ._dynamics import static_frame_angle as static_frame_angle
    from ._errors import GeometryError as GeometryError
    from ._errors import JboomError as JboomError
    from ._errors import OptimisationError as OptimisationError
    from ._errors import ParameterError as ParameterError
    from ._errors import SimulationError as SimulationError
    from ._grid import parse_values as parse_values
    from ._minimise import MinimiseResult as MinimiseResult
    from ._minimise import MinimiseSettings as MinimiseSettings
    from ._minimise import Status as Status
    from ._minimise import minimise as minimise
    from ._optimise import OptimisationResult as OptimisationResult
    from ._optimise import optimise_motion as optimise_motion
    from ._optimise import solve_constrained_motion as solve_constrained_motion
    from ._optimise import solve_motion as solve_motion
    from ._parameters import BoomParameters as BoomParameters
    from ._robust import OpenLoopResponse as OpenLoopResponse
    from ._robust import RobustCriterion as RobustCriterion
    from ._robust import open_loop_response as open_loop_response
    from ._simulation import FRAME_STARTS as FRAME_STARTS
    from ._simulation import FrameMeasures as FrameMeasures
    from ._simulation import Simulation as Simulation
    from ._simulation import SimulationSettings as SimulationSettings
    from ._simulation import check_simulation as check_simulation
    from ._simulation import fixed_steps_for as fixed_steps_for
    from ._simulation import frame_initial_angle as frame_initial_angle
    from ._simulation import frame_measures as frame_measures
    from ._simulation import integrate_frame as integrate_frame
    from ._simulation import simulate as simulate
    from ._sqp import SQPResult as SQPResult
    from ._sqp import SQPSettings as SQPSettings
    from ._sqp import sqp as sqp
    from ._sweep import FrameSettings as FrameSettings
    from ._sweep import PointResult as PointResult
    from ._sweep import broadcast_batch as broadcast_batch
    from ._sweep import frame_steps as frame_steps
    from ._sweep import solve_batch as solve_batch
    from ._sweep import solve_point as solve_point
    from ._sweep_runner import SweepConfig as SweepConfig
    from ._sweep_runner import run_sweep as run_sweep
    from ._sweep_runner import sweep_config_from_mapping as sweep_config_from_mapping
    from ._trajectory import END_CONDITIONS as END_CONDITIONS
    from ._trajectory import BoomMotion as BoomMotion
    from ._trajectory import Manoeuvre as Manoeuvre
    from ._trajectory import SplineSpace as SplineSpace
