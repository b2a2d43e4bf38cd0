"""``simulate``: one scenario, integrated by ``diffrax.diffeqsolve``; ``jax.vmap`` batches it.

Only the output channels are saved (``SaveAt(ts=..., fn=...)``): memory is set by the output
grid, not by the number of steps.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .channels import CHANNELS, column_name, surface_channels, warn_if_buckled
from .drive import Drive
from .forces import vector_field
from .model import Model, State, place
from .solver import SemiImplicit

__all__ = ["simulate", "Result", "SolveError", "CHANNEL_UNITS"]

# channel -> SI unit (column names of ``Result.to_pandas``): jaxdrill.channels
CHANNEL_UNITS = {k: c.unit for k, c in CHANNELS.items()}

_MESSAGES = {
    "nonlinear_max_steps_reached": (
        "the semi-implicit Newton iteration did not converge in a step: reduce dt, raise "
        "max_iterations (SemiImplicit), or widen the friction regularisation v_reg"),
    "max_steps_reached": "the solver reached max_steps before t1: raise max_steps or dt",
    "nonfinite": "the state became NaN/inf: check the parameters (masses, stiffnesses > 0)",
}


class SolveError(RuntimeError):
    """A simulation that failed, with the reason and what to change."""


class Result(eqx.Module):
    """Output channels on the time grid ``ts`` (SI), and the solver's result code.

    Surface: hookload, surface_torque, top_drive_speed, block_position, block_velocity.
    Downhole: bit_depth, hole_depth, wob, tob, doc, bit_speed, bit_velocity, rop.
    Per element (time x element): element_velocity, element_speed, element_tension,
    element_torque, element_md, element_normal_force, element_friction_force,
    element_friction_torque, element_buckling, element_compression_ratio
    (:data:`jaxdrill.channels.CHANNELS`). A run in which an element's compression exceeds its
    critical sinusoidal load warns (:func:`jaxdrill.channels.warn_if_buckled`).
    """

    ts: jnp.ndarray
    channels: dict
    result: diffrax.RESULTS
    stats: dict

    def __getattr__(self, name):
        ch = self.__dict__.get("channels", {})
        if name in ch:
            return ch[name]
        raise AttributeError(name)

    @property
    def ok(self):
        return self.result == diffrax.RESULTS.successful

    @property
    def bit_rpm(self):
        return self.channels["bit_speed"] * 60.0 / (2 * np.pi)

    @property
    def message(self) -> str:
        for name, text in _MESSAGES.items():
            if bool(jnp.all(self.result == getattr(diffrax.RESULTS, name))):
                return text
        return "successful" if bool(jnp.all(self.ok)) else "failed"

    def to_pandas(self):
        """A DataFrame indexed by time [s], one column per channel named ``name_unit``; element
        channels become one column per element (``element_speed_rad_per_s_3``)."""
        import pandas as pd

        cols = {}
        for name, arr in self.channels.items():
            a = np.asarray(arr)
            if a.ndim == 1:
                cols[column_name(name)] = a
            else:
                for i in range(a.shape[1]):
                    cols[column_name(name, i + 1)] = a[:, i]
        df = pd.DataFrame(cols, index=pd.Index(np.asarray(self.ts), name="time_s"))
        return df


def simulate(model: Model, drive: Drive, t1: float, *, dt: float = 5e-3, save_every=0.1,
             ts=None, y0: State | None = None, hole_depth=None, wob0=0.0, solver=None,
             adjoint=None, throw: bool = True, max_steps: int | None = None,
             progress: bool = False, control=None, channels=None) -> Result:
    """Simulate ``model`` under ``drive`` from t = 0 to ``t1`` [s].

    Starts from static equilibrium (:func:`jaxdrill.model.place`) unless ``y0`` is given (then
    ``model`` is used as placed). ``dt`` is the fixed step of the semi-implicit solver [s];
    outputs every ``save_every`` [s] or at ``ts``. Any diffrax ``solver`` may be passed
    (e.g. ``diffrax.Kvaerno5()`` with ``stepsize_controller`` defaults to adaptive PID then).
    ``adjoint`` defaults to ``RecursiveCheckpointAdjoint``; ``diffrax.ForwardMode()`` is the
    fast choice with ``jax.jacfwd`` for a few parameters. ``throw=False`` returns the failure in
    ``Result.result`` instead of raising (for vmapped sweeps).

    ``control`` (:class:`jaxdrill.control.Control`, default None: prescribed top-drive speed and
    block velocity) adds a dynamic top drive with a speed controller and/or an autodriller;
    ``drive`` then gives their set-points. ``y0`` may be a string ``State`` or a
    ``jaxdrill.control.ControlledState``. Other diffrax solvers integrate the controlled top drive
    through :func:`jaxdrill.control.vector_field`; the autodriller is a sampled-data controller
    that only the SemiImplicit solver updates.

    ``channels`` (names, default all) limits what is saved: less memory for long outputs, and
    with ``jax.jacfwd`` every saved value carries one tangent per parameter through the solve
    (a calibration that compares two channels saves only those).
    """
    if not t1 > 0:
        raise ValueError("t1 must be > 0 [s]")
    if not dt > 0:
        raise ValueError("dt must be > 0 [s]")
    if isinstance(drive, Drive):
        drive = drive.unlabelled()  # static labels would key a new compilation
    if y0 is None:
        model, y0 = place(model, hole_depth, wob0)
    term, channels_fn, args = vector_field, surface_channels, (model, drive, control)
    if control is not None:
        from . import control as ctl

        if (control.autodriller is not None and solver is not None
                and not isinstance(solver, SemiImplicit)):
            raise ValueError("simulate: the autodriller is a sampled-data controller that only "
                             "the SemiImplicit solver updates; use solver=None (SemiImplicit) or "
                             "a Control without autodriller")
        y0 = ctl.wrap_initial_state(model, drive, control, y0)
        term, channels_fn = ctl.vector_field, ctl.controlled_channels
    if ts is None:
        n_out = int(math.floor(t1 / save_every + 1e-9)) + 1
        ts = jnp.linspace(0.0, save_every * (n_out - 1), n_out)
    ts = jnp.asarray(ts, dtype=float)
    if channels is not None:
        channels_fn = _select(channels_fn, channels, y0, args)
    solver = SemiImplicit() if solver is None else solver
    if isinstance(solver, SemiImplicit):
        controller = diffrax.ConstantStepSize()
    else:
        controller = diffrax.PIDController(rtol=1e-6, atol=1e-8)
    if max_steps is None:
        max_steps = int(math.ceil(t1 / dt)) + 16 if isinstance(solver, SemiImplicit) else 10**6
    kwargs = {}
    if progress:
        # about 100 updates in all, so logs in CI stay short
        kwargs["progress_meter"] = diffrax.TqdmProgressMeter(
            refresh_steps=max(1, int(t1 / dt) // 100))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(term), solver, t0=0.0, t1=t1, dt0=dt, y0=y0,
        args=args, saveat=diffrax.SaveAt(ts=ts, fn=channels_fn),
        stepsize_controller=controller, max_steps=max_steps, throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        **kwargs,
    )
    res = Result(ts=ts, channels=sol.ys, result=sol.result,
                 stats={"num_steps": sol.stats["num_steps"]})
    if throw:
        res = _raise_if_failed(res)
    warn_if_buckled(res)  # an element compressed above its critical sinusoidal load
    return res


def _select(channels_fn, names, y0, args):
    """``channels_fn`` restricted to ``names`` (an unknown name is an error that lists the
    available ones)."""
    names = (names,) if isinstance(names, str) else tuple(names)
    known = jax.eval_shape(channels_fn, 0.0, y0, args).keys()
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ValueError(f"simulate: channels {unknown or names!r} unknown or empty; "
                         f"available: {', '.join(sorted(known))}")

    def fn(t, y, a):
        out = channels_fn(t, y, a)
        return {n: out[n] for n in names}

    return fn


def _raise_if_failed(res: Result) -> Result:
    if isinstance(res.result._value, jax.core.Tracer):
        # under jit: diffrax-style runtime error with the reason
        msg = "jaxdrill.simulate failed: " + _MESSAGES["nonlinear_max_steps_reached"]
        ch = eqx.error_if(res.channels, res.result != diffrax.RESULTS.successful, msg)
        return eqx.tree_at(lambda r: r.channels, res, ch)
    if not bool(jnp.all(res.ok)):
        raise SolveError(f"jaxdrill.simulate failed: {res.message}")
    return res
