"""jaxdrill: differentiable drill-string dynamics in JAX.

The public API is what this file re-exports; the code lives in modules named for the physics.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import units as units  # noqa: E402
from .bit import Formation as Formation  # noqa: E402
from .drive import Drive as Drive, Phase as Phase, Schedule as Schedule  # noqa: E402
from .drive import from_log as drive_from_log, from_phases as drive_from_phases  # noqa: E402
from .model import Model as Model, State as State, Well as Well  # noqa: E402
from .model import build_model as build_model, place as place  # noqa: E402
from .simulate import Result as Result, SolveError as SolveError  # noqa: E402
from .simulate import simulate as simulate  # noqa: E402
from .solver import SemiImplicit as SemiImplicit  # noqa: E402
from .string import HWDP as HWDP, Bit as Bit, Collar as Collar  # noqa: E402
from .string import DrillPipe as DrillPipe, DrillString as DrillString  # noqa: E402
from .string import Stabiliser as Stabiliser  # noqa: E402
from .trajectory import Survey as Survey  # noqa: E402

__version__ = "0.1.0"
