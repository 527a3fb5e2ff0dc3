"""Names of the public API (`hphjax/__init__.py` imports them lazily) for type checkers."""

__version__: str

from hphjax.analysis.excitation import Excitation as Excitation
from hphjax.analysis.excitation import excite as excite
from hphjax.analysis.identification import IdentifyOptions as IdentifyOptions
from hphjax.analysis.identification import identify as identify
from hphjax.analysis.identification import identify_excited as identify_excited
from hphjax.analysis.orbit import FloquetResult as FloquetResult
from hphjax.analysis.orbit import floquet as floquet
from hphjax.analysis.orbit import period_steps as period_steps
from hphjax.analysis.stability import match_exponents as match_exponents
from hphjax.analysis.stability import spectral_radius as spectral_radius
from hphjax.analysis.verdicts import VERDICTS as VERDICTS
from hphjax.io.progress import ProgressBar as ProgressBar
from hphjax.model.api import configure as configure
from hphjax.model.api import simulate as simulate
from hphjax.model.api import simulator as simulator
from hphjax.model.design import Design as Design
from hphjax.model.hover import TrimResult as TrimResult
from hphjax.model.hover import trim as trim
from hphjax.model.hover import trimmed_design as trimmed_design
from hphjax.model.rollout import Simulator as Simulator
from hphjax.model.rollout import Trajectory as Trajectory
from hphjax.model.rollout import make_simulator as make_simulator
from hphjax.optimize.gradients import sensitivity as sensitivity
from hphjax.optimize.tuning import Constraints as Constraints
from hphjax.optimize.tuning import tune as tune
from hphjax.sweep import Analysis as Analysis
from hphjax.sweep import FloquetOptions as FloquetOptions
from hphjax.sweep import load_sweep as load_sweep
from hphjax.sweep import make_grid as make_grid
from hphjax.sweep import run_sweep as run_sweep
from hphjax.vehicle.config import load_vehicle as load_vehicle
from hphjax.vehicle.config import presets as presets
from hphjax.vehicle.errors import ConfigError as ConfigError
from hphjax.vehicle.params import PARAMETERS as PARAMETERS
from hphjax.vehicle.params import get_values as get_values
from hphjax.vehicle.params import parse_params as parse_params
from hphjax.vehicle.params import set_values as set_values
from hphjax.vehicle.schema import Vehicle as Vehicle

__all__ = [
    "Analysis", "ConfigError", "Constraints", "Design", "Excitation", "FloquetOptions",
    "FloquetResult", "IdentifyOptions", "PARAMETERS", "ProgressBar", "Simulator", "Trajectory",
    "TrimResult",
    "VERDICTS", "Vehicle", "configure", "excite", "floquet", "get_values", "identify",
    "identify_excited", "load_sweep", "load_vehicle", "make_grid", "make_simulator",
    "match_exponents", "parse_params", "period_steps", "presets", "run_sweep", "sensitivity",
    "set_values", "simulate", "simulator", "spectral_radius", "trim", "trimmed_design",
    "tune",
]
