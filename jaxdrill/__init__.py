"""jaxdrill: differentiable drill-string dynamics in JAX.

The public API is what this file re-exports; the code lives in modules named for the physics.
The names are loaded lazily (PEP 562): ``import jaxdrill`` does not import JAX, so the command
line answers ``--help`` at once; the first use of ``jaxdrill.simulate`` (or any submodule
import) loads what it needs.

Settings applied at import, before any JAX computation (``import jaxdrill`` or any
``import jaxdrill.<module>`` runs this file first):
- float64 (simulation and fitting need it): ``JAX_ENABLE_X64=1`` when JAX is not imported
  yet, ``jax.config.update("jax_enable_x64", True)`` when it is;
- on CPU, one XLA setting (loops compiled into single calls, :mod:`jaxdrill._xla`) added to
  ``XLA_FLAGS`` when JAX has not started yet;
- the persistent compilation cache (:mod:`jaxdrill.cache`; off with ``JAXDRILL_CACHE=0``).
Import jaxdrill before running other JAX code.
"""

from __future__ import annotations

import importlib as _importlib
import os as _os
import sys as _sys
import types as _types

from . import _xla, cache

_xla.configure()
if "jax" in _sys.modules:
    _sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    _os.environ["JAX_ENABLE_X64"] = "1"
cache.configure()

# public name -> (module, attribute); None: the module itself
_EXPORTS = {
    "twodof": ("twodof", None), "units": ("units", None),
    "Formation": ("bit", "Formation"),
    "Drive": ("drive", "Drive"), "Phase": ("drive", "Phase"), "Schedule": ("drive", "Schedule"),
    "drive_from_log": ("drive", "from_log"), "drive_from_phases": ("drive", "from_phases"),
    "Model": ("model", "Model"), "State": ("model", "State"), "Well": ("model", "Well"),
    "build_model": ("model", "build_model"), "place": ("model", "place"),
    "Result": ("simulate", "Result"), "SolveError": ("simulate", "SolveError"),
    "simulate": ("simulate", "simulate"),
    "SemiImplicit": ("solver", "SemiImplicit"),
    "HWDP": ("string", "HWDP"), "Bit": ("string", "Bit"), "Collar": ("string", "Collar"),
    "DrillPipe": ("string", "DrillPipe"), "DrillString": ("string", "DrillString"),
    "Stabiliser": ("string", "Stabiliser"),
    "Survey": ("trajectory", "Survey"),
}

__all__ = list(_EXPORTS)

__version__ = "0.1.0"


def __getattr__(name):
    try:
        mod, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'jaxdrill' has no attribute {name!r}") from None
    module = _importlib.import_module(f".{mod}", __name__)
    value = module if attr is None else getattr(module, attr)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


class _Package(_types.ModuleType):
    """``jaxdrill.simulate`` is the function, not the module of the same name: Python sets the
    package attribute to a submodule when it is first imported; this keeps the function (as
    the eager imports of this file used to)."""

    def __setattr__(self, name, value):
        if name == "simulate" and isinstance(value, _types.ModuleType):
            value = value.simulate
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
