"""jboom: optimal luffing motion of a hydraulic crane boom on an elastic base, in JAX.

The public API. Every name is defined in a private module of its own concept and re-exported
here; `_EXPORTS` is the one list of them (`__all__` is made from it, and a test checks the
`TYPE_CHECKING` imports below against it). Names load on first use (PEP 562), so that
`jboom --help` and the CLI's start-up do not pay for JAX and equinox before they are needed.

Two public submodules load on first access too: `jboom.reference` (the independent scipy and
CasADi reference solvers) and `jboom.io` (writing results: atomic folders, provenance,
figures).
"""

import importlib.metadata
from typing import TYPE_CHECKING

from ._lazy import lazy_exports

__version__ = importlib.metadata.version("jboom")

#: public name -> private module that defines it
_EXPORTS = {
    "BASELINES": "_motion.baselines",
    "ShapedMotion": "_motion.baselines",
    "baseline_motion": "_motion.baselines",
    "cubic_motion": "_motion.baselines",
    "input_shaped_motion": "_motion.baselines",
    "quintic_motion": "_motion.baselines",
    "RMSTorque": "_criteria.criteria",
    "TERMS": "_criteria.criteria",
    "TorqueRate": "_criteria.criteria",
    "WeightedCriterion": "_criteria.criteria",
    "criterion_terms": "_criteria.criteria",
    "mean_square_torque": "_criteria.criteria",
    "mean_square_torque_rate": "_criteria.criteria",
    "CylinderResult": "_problems.cylinder",
    "CylinderSimulation": "_simulation.cylinder",
    "cylinder_end_angles": "_problems.cylinder",
    "evaluate_cylinder_motion": "_problems.cylinder",
    "fit_command": "_problems.cylinder",
    "held_frame_angle": "_simulation.cylinder",
    "optimize_cylinder_motion": "_problems.cylinder",
    "simulate_cylinder": "_simulation.cylinder",
    "boom_torque": "_model.dynamics",
    "check_geometry": "_model.dynamics",
    "cylinder_length": "_model.dynamics",
    "frame_acceleration": "_model.dynamics",
    "frame_energy": "_model.dynamics",
    "frame_natural_frequency": "_model.dynamics",
    "holding_torque": "_model.dynamics",
    "residual_amplitude": "_model.dynamics",
    "rod_force": "_model.dynamics",
    "static_frame_angle": "_model.dynamics",
    "torque_rate": "_model.dynamics",
    "DerivativeError": "_errors",
    "GeometryError": "_errors",
    "JboomError": "_errors",
    "OptimizationError": "_errors",
    "OutputFolderError": "_errors",
    "ParameterError": "_errors",
    "SimulationError": "_errors",
    "ConstraintViolation": "_criteria.constraints",
    "residual_constraint": "_criteria.constraints",
    "MotionConstraints": "_criteria.constraints",
    "MinimizeResult": "_optim.minimize",
    "MinimizeSettings": "_optim.minimize",
    "Status": "_optim.minimize",
    "minimize": "_optim.minimize",
    "newton_direction": "_optim.minimize",
    "SQPResult": "_optim.sqp",
    "SQPSettings": "_optim.sqp",
    "sqp": "_optim.sqp",
    "OPTIONS": "_problems.schema",
    "options_table": "_problems.schema",
    "Problem": "_problems.problem",
    "OptimizeRun": "_studies.optimize_run",
    "optimize": "_studies.optimize_run",
    "CodesignResult": "_problems.codesign",
    "codesign_mounting": "_problems.codesign",
    "MountingConstraint": "_problems.mounting",
    "MountingDesign": "_problems.mounting",
    "design_mounting": "_problems.mounting",
    "DesignSensitivities": "_problems.design_sensitivity",
    "design_sensitivities": "_problems.design_sensitivity",
    "OptimizationResult": "_problems.boom",
    "optimize_motion": "_problems.boom",
    "solve_motion": "_problems.boom",
    "constraint_simulation": "_problems.boom",
    "frame_end_forward": "_simulation.sensitivities",
    "residual_and_jacobian": "_problems.zero_residual",
    "solve_zero_residual": "_problems.zero_residual",
    "BoomParameters": "_model.parameters",
    "OpenLoopResponse": "_studies.robust",
    "RobustCriterion": "_studies.robust",
    "open_loop_response": "_studies.robust",
    "FRAME_STARTS": "_simulation.frame",
    "FrameMeasures": "_simulation.frame",
    "Simulation": "_simulation.frame",
    "SimulationSettings": "_simulation.frame",
    "check_simulation": "_simulation.frame",
    "equal_step_settings": "_simulation.frame",
    "equal_steps": "_simulation.integrate",
    "integrate": "_simulation.integrate",
    "fixed_steps_for": "_simulation.frame",
    "frame_initial_angle": "_simulation.frame",
    "frame_measures": "_simulation.frame",
    "simulate": "_simulation.frame",
    "Measures": "_simulation.measures",
    "measure": "_simulation.measures",
    "motion_measures": "_simulation.measures",
    "save_points_for": "_simulation.measures",
    "UnrolledDopri8": "_simulation.solver",
    "FrameSettings": "_studies.batch",
    "PointResult": "_studies.batch",
    "broadcast_batch": "_studies.batch",
    "frame_steps": "_studies.batch",
    "solve_batch": "_studies.batch",
    "solve_point": "_studies.batch",
    "SweepConfig": "_studies.sweep",
    "run_sweep": "_studies.sweep",
    "VALIDATION_CHECKS": "_studies.validation",
    "ValidationReport": "_studies.validation",
    "ValidationRow": "_studies.validation",
    "validate": "_studies.validation",
    "load_sweep": "_io.dataset",
    "END_CONDITIONS": "_motion.trajectory",
    "BoomMotion": "_motion.trajectory",
    "Manoeuvre": "_motion.trajectory",
    "SplineSpace": "_motion.trajectory",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals(), submodules=("io", "reference"))


if TYPE_CHECKING:
    from ._criteria.constraints import ConstraintViolation as ConstraintViolation
    from ._criteria.constraints import MotionConstraints as MotionConstraints
    from ._criteria.constraints import residual_constraint as residual_constraint
    from ._criteria.criteria import TERMS as TERMS
    from ._criteria.criteria import RMSTorque as RMSTorque
    from ._criteria.criteria import TorqueRate as TorqueRate
    from ._criteria.criteria import WeightedCriterion as WeightedCriterion
    from ._criteria.criteria import criterion_terms as criterion_terms
    from ._criteria.criteria import mean_square_torque as mean_square_torque
    from ._criteria.criteria import mean_square_torque_rate as mean_square_torque_rate
    from ._errors import DerivativeError as DerivativeError
    from ._errors import GeometryError as GeometryError
    from ._errors import JboomError as JboomError
    from ._errors import OptimizationError as OptimizationError
    from ._errors import OutputFolderError as OutputFolderError
    from ._errors import ParameterError as ParameterError
    from ._errors import SimulationError as SimulationError
    from ._io.dataset import load_sweep as load_sweep
    from ._model.dynamics import boom_torque as boom_torque
    from ._model.dynamics import check_geometry as check_geometry
    from ._model.dynamics import cylinder_length as cylinder_length
    from ._model.dynamics import frame_acceleration as frame_acceleration
    from ._model.dynamics import frame_energy as frame_energy
    from ._model.dynamics import frame_natural_frequency as frame_natural_frequency
    from ._model.dynamics import holding_torque as holding_torque
    from ._model.dynamics import residual_amplitude as residual_amplitude
    from ._model.dynamics import rod_force as rod_force
    from ._model.dynamics import static_frame_angle as static_frame_angle
    from ._model.dynamics import torque_rate as torque_rate
    from ._model.parameters import BoomParameters as BoomParameters
    from ._motion.baselines import BASELINES as BASELINES
    from ._motion.baselines import ShapedMotion as ShapedMotion
    from ._motion.baselines import baseline_motion as baseline_motion
    from ._motion.baselines import cubic_motion as cubic_motion
    from ._motion.baselines import input_shaped_motion as input_shaped_motion
    from ._motion.baselines import quintic_motion as quintic_motion
    from ._motion.trajectory import END_CONDITIONS as END_CONDITIONS
    from ._motion.trajectory import BoomMotion as BoomMotion
    from ._motion.trajectory import Manoeuvre as Manoeuvre
    from ._motion.trajectory import SplineSpace as SplineSpace
    from ._optim.minimize import MinimizeResult as MinimizeResult
    from ._optim.minimize import MinimizeSettings as MinimizeSettings
    from ._optim.minimize import Status as Status
    from ._optim.minimize import minimize as minimize
    from ._optim.minimize import newton_direction as newton_direction
    from ._optim.sqp import SQPResult as SQPResult
    from ._optim.sqp import SQPSettings as SQPSettings
    from ._optim.sqp import sqp as sqp
    from ._problems.boom import OptimizationResult as OptimizationResult
    from ._problems.boom import constraint_simulation as constraint_simulation
    from ._problems.boom import optimize_motion as optimize_motion
    from ._problems.boom import solve_motion as solve_motion
    from ._problems.codesign import CodesignResult as CodesignResult
    from ._problems.codesign import codesign_mounting as codesign_mounting
    from ._problems.cylinder import CylinderResult as CylinderResult
    from ._problems.cylinder import cylinder_end_angles as cylinder_end_angles
    from ._problems.cylinder import evaluate_cylinder_motion as evaluate_cylinder_motion
    from ._problems.cylinder import fit_command as fit_command
    from ._problems.cylinder import optimize_cylinder_motion as optimize_cylinder_motion
    from ._problems.design_sensitivity import DesignSensitivities as DesignSensitivities
    from ._problems.design_sensitivity import design_sensitivities as design_sensitivities
    from ._problems.mounting import MountingConstraint as MountingConstraint
    from ._problems.mounting import MountingDesign as MountingDesign
    from ._problems.mounting import design_mounting as design_mounting
    from ._problems.problem import Problem as Problem
    from ._problems.schema import OPTIONS as OPTIONS
    from ._problems.schema import options_table as options_table
    from ._problems.zero_residual import residual_and_jacobian as residual_and_jacobian
    from ._problems.zero_residual import solve_zero_residual as solve_zero_residual
    from ._simulation.cylinder import CylinderSimulation as CylinderSimulation
    from ._simulation.cylinder import held_frame_angle as held_frame_angle
    from ._simulation.cylinder import simulate_cylinder as simulate_cylinder
    from ._simulation.frame import FRAME_STARTS as FRAME_STARTS
    from ._simulation.frame import FrameMeasures as FrameMeasures
    from ._simulation.frame import Simulation as Simulation
    from ._simulation.frame import SimulationSettings as SimulationSettings
    from ._simulation.frame import check_simulation as check_simulation
    from ._simulation.frame import equal_step_settings as equal_step_settings
    from ._simulation.frame import fixed_steps_for as fixed_steps_for
    from ._simulation.frame import frame_initial_angle as frame_initial_angle
    from ._simulation.frame import frame_measures as frame_measures
    from ._simulation.frame import simulate as simulate
    from ._simulation.integrate import equal_steps as equal_steps
    from ._simulation.integrate import integrate as integrate
    from ._simulation.measures import Measures as Measures
    from ._simulation.measures import measure as measure
    from ._simulation.measures import motion_measures as motion_measures
    from ._simulation.measures import save_points_for as save_points_for
    from ._simulation.sensitivities import frame_end_forward as frame_end_forward
    from ._simulation.solver import UnrolledDopri8 as UnrolledDopri8
    from ._studies.batch import FrameSettings as FrameSettings
    from ._studies.batch import PointResult as PointResult
    from ._studies.batch import broadcast_batch as broadcast_batch
    from ._studies.batch import frame_steps as frame_steps
    from ._studies.batch import solve_batch as solve_batch
    from ._studies.batch import solve_point as solve_point
    from ._studies.optimize_run import OptimizeRun as OptimizeRun
    from ._studies.optimize_run import optimize as optimize
    from ._studies.robust import OpenLoopResponse as OpenLoopResponse
    from ._studies.robust import RobustCriterion as RobustCriterion
    from ._studies.robust import open_loop_response as open_loop_response
    from ._studies.sweep import SweepConfig as SweepConfig
    from ._studies.sweep import run_sweep as run_sweep
    from ._studies.validation import VALIDATION_CHECKS as VALIDATION_CHECKS
    from ._studies.validation import ValidationReport as ValidationReport
    from ._studies.validation import ValidationRow as ValidationRow
    from ._studies.validation import validate as validate
