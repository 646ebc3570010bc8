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
    "RMSTorque": "_criteria",
    "mean_square_torque": "_criteria",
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
    "MinimiseResult": "_minimise",
    "MinimiseSettings": "_minimise",
    "Status": "_minimise",
    "minimise": "_minimise",
    "OptimisationResult": "_optimise",
    "optimise_motion": "_optimise",
    "solve_motion": "_optimise",
    "BoomParameters": "_parameters",
    "FRAME_STARTS": "_simulation",
    "Simulation": "_simulation",
    "SimulationSettings": "_simulation",
    "check_simulation": "_simulation",
    "frame_initial_angle": "_simulation",
    "integrate_frame": "_simulation",
    "simulate": "_simulation",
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
    from ._criteria import RMSTorque as RMSTorque
    from ._criteria import mean_square_torque as mean_square_torque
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
    from ._minimise import MinimiseResult as MinimiseResult
    from ._minimise import MinimiseSettings as MinimiseSettings
    from ._minimise import Status as Status
    from ._minimise import minimise as minimise
    from ._optimise import OptimisationResult as OptimisationResult
    from ._optimise import optimise_motion as optimise_motion
    from ._optimise import solve_motion as solve_motion
    from ._parameters import BoomParameters as BoomParameters
    from ._simulation import FRAME_STARTS as FRAME_STARTS
    from ._simulation import Simulation as Simulation
    from ._simulation import SimulationSettings as SimulationSettings
    from ._simulation import check_simulation as check_simulation
    from ._simulation import frame_initial_angle as frame_initial_angle
    from ._simulation import integrate_frame as integrate_frame
    from ._simulation import simulate as simulate
    from ._trajectory import END_CONDITIONS as END_CONDITIONS
    from ._trajectory import BoomMotion as BoomMotion
    from ._trajectory import Manoeuvre as Manoeuvre
    from ._trajectory import SplineSpace as SplineSpace
