"""``simulate``: one scenario, integrated by ``diffrax.diffeqsolve``; ``jax.vmap`` batches it.

Only the output channels are saved (``SaveAt(ts=..., fn=...)``): memory is set by the output
grid, not by the number of steps.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import warnings

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _export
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
    "nonfinite": ("the state became non-finite (NaN/inf) during the solve: a parameter, the "
                  "drive or the initial state is not finite or not physical (masses, inertias, "
                  "stiffnesses must be > 0), or the step diverged: check the inputs "
                  "(jaxdrill.sanity checks them before a solve), then reduce dt"),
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
             progress: bool = False, control=None, channels=None, check: bool = True) -> Result:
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

    Compilation: ``t1`` and ``dt`` reach diffrax as arrays, the output grid is padded to a few
    sizes (at most 1/8 more; the padding is cut off), ``max_steps`` is rounded up to a power of
    two, the channel
    selection compares by value and the drive's labels are dropped, so runs that differ in
    them (and in drive values or phase durations of the same number of phases) share one
    compilation; with JAX's persistent cache (:mod:`jaxdrill.cache`) a later process reuses
    it too. ``progress=True`` draws a progress bar between segments of the solve (no host
    callback inside the compiled program, so it is cached as well; the segments take the same
    steps, so the result is the one without the bar).

    ``check`` (default True) runs :mod:`jaxdrill.sanity` on concrete inputs before the solve:
    parameter values (a NaN or a negative mass is reported as such), a finite ``y0``, ``wob0``
    within the string's weight, the size of the outputs, and the accuracy guard on ``dt`` (a
    :class:`~jaxdrill.sanity.SanityWarning` with the step that would satisfy it).
    """
    from . import sanity

    concrete = not _traced((t1, dt, save_every))
    if concrete:
        for name, v in (("t1", t1), ("dt", dt), ("save_every", save_every)):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 and finite [s] (got {v!r})")
    if isinstance(drive, Drive):
        drive = drive.unlabelled()  # static labels would key a new compilation
    eager = concrete and not _traced((model, drive, control, y0, hole_depth, wob0))
    if check:
        sanity.check_model(model)
        if y0 is None:
            sanity.check_start(model, hole_depth, wob0)
        else:
            sanity.check_state(y0)
    if y0 is None:
        if eager:
            sanity.check_start(model, hole_depth, wob0, only_placement=True)
            model, y0 = _place(model, None if hole_depth is None else jnp.asarray(
                hole_depth, float), jnp.asarray(wob0, float))
        else:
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
        if not concrete:
            raise ValueError("simulate: with a traced t1 or save_every pass ts (the output times)")
        n_out = int(math.floor(t1 / save_every + 1e-9)) + 1
        ts = np.linspace(0.0, save_every * (n_out - 1), n_out)
    elif not _traced(ts):
        ts = np.asarray(ts, dtype=float)
        n_out = ts.size
    else:
        n_out = None
    if n_out is not None and concrete:
        # checked here, not inside the compiled program (see _checked_on_host)
        if ts.ndim != 1 or ts.size < 1 or not np.all(np.isfinite(ts)):
            raise ValueError("simulate: ts must be a non-empty 1-D array of finite times [s]")
        if np.any(np.diff(ts) < 0) or ts[0] < 0 or ts[-1] > t1 * (1 + 1e-9):
            raise ValueError(f"simulate: ts must be non-decreasing within [0, t1 = {t1:g}] s "
                             f"(got {ts[0]:g} .. {ts[-1]:g})")
        ts = np.minimum(ts, t1)  # rounding of save_every * k may pass t1 by an ulp
    if channels is not None:
        channels_fn = _select(channels_fn, channels, y0, args)
    solver = SemiImplicit() if solver is None else solver
    fixed = isinstance(solver, SemiImplicit)
    if fixed:
        controller = diffrax.ConstantStepSize()
    else:
        controller = diffrax.PIDController(rtol=1e-6, atol=1e-8)
    if max_steps is None:
        if fixed and not concrete:
            raise ValueError("simulate: with a traced t1 or dt pass max_steps (an upper bound "
                             "of t1 / dt)")
        # eager runs (concrete inputs: nothing to differentiate) round the bound up to a
        # power of two, so runs of similar length share one compilation; a traced solve keeps
        # it tight (reverse mode keeps every one of max_steps steps: _default_adjoint)
        bound = int(math.ceil(t1 / dt)) + 16 if fixed else 10**6
        max_steps = _pow2(bound) if fixed and eager else bound
    if check and concrete and n_out is not None:
        sanity.check_run(model, t1, dt, n_out, n_per_element=_n_element_channels(
            channels_fn, y0, args))
    if adjoint is None:
        adjoint = _default_adjoint(fixed and not eager, max_steps, y0)
    solve = _Solve(term, solver, controller, adjoint, channels_fn, args)
    if eager and n_out is not None:
        segments = _segments(float(t1), float(dt), ts, 50 if progress and fixed else 1)
        ys, result, steps = solve.segmented(y0, segments, progress, max_steps)
        res = Result(ts=jnp.asarray(ts), channels=ys, result=result,
                     stats={"num_steps": steps})
    else:
        if progress:
            # under tracing the bar comes from diffrax's host callback (not cacheable)
            solve = _Solve(term, solver, controller, adjoint, channels_fn, args,
                           diffrax.TqdmProgressMeter(refresh_steps=max(1, max_steps // 100)))
        ts = jnp.asarray(ts, dtype=float)
        sol = solve(y0, 0.0, t1, dt, ts, max_steps)
        res = Result(ts=ts, channels=sol.ys, result=sol.result,
                     stats={"num_steps": sol.stats["num_steps"]})
    if throw:
        res = _raise_if_failed(res)
    warn_if_buckled(res)  # an element compressed above its critical sinusoidal load
    return res


# memory allowed for keeping every step of a differentiable solve (see _default_adjoint)
ALL_STEPS_BYTES = 512 * 1024**2


def _default_adjoint(traced_fixed: bool, max_steps: int, y0):
    """The reverse-mode adjoint of a solve: ``RecursiveCheckpointAdjoint`` keeping every step
    (``checkpoints = max_steps``) where that fits in :data:`ALL_STEPS_BYTES`.

    equinox's recursive checkpointing (the default ``checkpoints=None``) returns wrong
    reverse-mode gradients for some step counts when the solve saves at ``ts`` (equinox
    0.13.8 / diffrax 0.7.2; measured: a damped oscillator under plain Euler, 51 saves, tight
    ``max_steps`` = steps + 16, wrong by 17 % at 3500 and 3750 steps and right at every
    other multiple of 250 from 500 to 8000; a 5000-step solve wrong with 113 or 127
    checkpoints; ``experiments/benchmarks/checkpoint_gradient_bug.py``). Keeping every step
    takes equinox's special case, which recomputes nothing and was right in every case tried.
    Eager solves are not differentiated: they keep the default (one compiled program with
    the solves that are). Above the memory bound the default comes back, with a warning."""
    if not traced_fixed:
        return diffrax.RecursiveCheckpointAdjoint()
    per_step = 4 * sum(int(np.prod(x.shape)) * jnp.dtype(x.dtype).itemsize
                       for x in jax.tree.leaves(y0)) + 1024
    if max_steps * per_step <= ALL_STEPS_BYTES:
        return diffrax.RecursiveCheckpointAdjoint(checkpoints=max_steps)
    warnings.warn(
        f"jaxdrill.simulate: {max_steps} steps are too many to keep every step for reverse-"
        f"mode gradients (about {max_steps * per_step / 1e9:.1f} GB); recursive checkpointing "
        "is used instead, whose gradients equinox gets wrong for some step counts (see "
        "jaxdrill.simulate._default_adjoint). If you differentiate this solve in reverse "
        "mode, check the gradient against adjoint=diffrax.ForwardMode() with jax.jacfwd, or "
        "shorten the solve; a solve that is not differentiated is not affected.",
        RuntimeWarning, stacklevel=3)
    return diffrax.RecursiveCheckpointAdjoint()


def _traced(x) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))


def _bucket(n: int) -> int:
    """``n`` rounded up to m 2^e with 8 <= m < 16 (at most 1/8 more): few distinct sizes, so
    runs of similar length share one compilation."""
    if n <= 16:
        return 16
    e = n.bit_length() - 4
    m = -(-n // (1 << e))
    return m << e


def _pow2(n: int) -> int:
    """``n`` rounded up to a power of two: the step bound of the segments of an eager solve
    (primal only; the default ``max_steps`` of a solve that may be differentiated is tight, see
    :func:`simulate`)."""
    return 1 << max(4, (n - 1).bit_length())


@eqx.filter_jit
def _place(model, hole_depth, wob0):
    """:func:`jaxdrill.model.place` compiled as one program (one cache entry instead of dozens of
    small eager ones)."""
    with _checked_on_host():
        return place(model, hole_depth, wob0)


def _n_element_channels(channels_fn, y0, args) -> int:
    """Number of per-element channels ``channels_fn`` saves (for the size estimate)."""
    shapes = jax.eval_shape(channels_fn, 0.0, y0, args)
    return sum(1 for s in shapes.values() if len(s.shape) >= 1)


@eqx.filter_jit
def _channels_program(channels_fn, t, y, args):
    return channels_fn(t, y, args)


@dataclasses.dataclass(frozen=True)
class _TracedOnce:
    """The save function as a nested compiled function: diffrax traces the save function six
    times for one solve (three traces of the step loop, saving inside each and at its end);
    compiled, its trace is made once. Equal for equal channel functions, so diffeqsolve's own
    cache still hits on the next call."""

    channels_fn: object

    def __call__(self, t, y, args):
        return _channels_program(self.channels_fn, t, y, args)


class _Solve(eqx.Module):
    """One ``diffeqsolve`` of the model, and the same solve in step-aligned segments."""

    term: object = eqx.field(static=True)
    solver: object
    controller: object
    adjoint: object
    channels_fn: object = eqx.field(static=True)
    args: tuple
    meter: object = None

    def __call__(self, y0, t0, t1, dt, ts, max_steps, final_state=False):
        fn = _TracedOnce(self.channels_fn)
        if final_state:
            saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=fn),
                                          diffrax.SubSaveAt(t1=True)])
        else:
            saveat = diffrax.SaveAt(ts=ts, fn=fn)
        kw = {} if self.meter is None else {"progress_meter": self.meter}
        return diffrax.diffeqsolve(
            diffrax.ODETerm(self.term), self.solver, t0=jnp.asarray(t0, float),
            t1=jnp.asarray(t1, float), dt0=jnp.asarray(dt, float), y0=y0, args=self.args,
            saveat=saveat, stepsize_controller=self.controller, max_steps=max_steps,
            throw=False, adjoint=self.adjoint, **kw)

    def eager(self, y0, t0, t1, dt, ts, max_steps, final_state=False):
        """One solve with concrete inputs, through a stored traced program when there is one
        (:mod:`jaxdrill._export`: a later process skips the tracing). Returns the saved
        channels, the result code, the step count and (``final_state``) the state at t1."""

        def run(solve, y0, t0, t1, dt, ts):
            sol = solve(y0, t0, t1, dt, ts, max_steps, final_state)
            out, final = sol.ys if final_state else (sol.ys, None)
            final = () if final is None else tuple(jax.tree.leaves(
                jax.tree.map(lambda x: x[0], final)))
            return out, (sol.result._value, sol.stats["num_steps"]) + final

        # committed arrays throughout (the first segment's start from placement is not, the
        # later ones are): one compiled program for every segment, not two
        args = jax.device_put((self, y0, *(jnp.asarray(v, float) for v in (t0, t1, dt, ts))),
                              jax.devices()[0])
        with _checked_on_host():
            out, rest = _export.call(f"simulate.solve/{max_steps}/{final_state}", run, *args)
        result = jax.tree.unflatten(jax.tree.structure(diffrax.RESULTS.successful), [rest[0]])
        final = (jax.tree.unflatten(jax.tree.structure(y0), list(rest[2:])) if final_state
                 else None)
        return out, result, rest[1], final

    def segmented(self, y0, segments, progress, max_steps):
        """Solve segment by segment (``segments``: (t0, t1, ts padded, n valid)); returns the
        outputs (host arrays cut to the valid samples, on the device), the result code and the
        total step count. After a failure the remaining outputs are inf, as diffrax fills
        them."""
        if len(segments) == 1:
            t0, t1, h, ts, n = segments[0]
            out, result, steps, _ = self.eager(y0, t0, t1, h, ts, max_steps)
            ys = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[:n]), out)
            return ys, result, steps
        from ._progress import Bar, Spinner

        seg_steps = _pow2(max(int(math.ceil((b - a) / h)) for a, b, h, _, _ in segments) + 16)
        seg_steps = min(seg_steps, max_steps)
        parts, steps, result, y = [], 0, diffrax.RESULTS.successful, y0
        spinner = Spinner("jaxdrill: compiling…") if progress else None
        bar = None
        try:
            for i, (a, b, h, ts, n) in enumerate(segments):
                out, seg_result, seg_n, final = self.eager(y, a, b, h, ts, seg_steps,
                                                           final_state=True)
                parts.append(jax.tree.map(lambda x: np.asarray(x)[:n], out))
                steps += int(seg_n)
                if spinner is not None:
                    spinner.close()
                    spinner = None
                    bar = Bar(segments[-1][1], desc="jaxdrill: simulating", unit="s")
                if bar is not None:
                    bar.to(b)
                if not bool(seg_result == diffrax.RESULTS.successful):
                    result = seg_result
                    rest = sum(s[4] for s in segments[i + 1:])
                    if rest:
                        parts.append(jax.tree.map(
                            lambda x: np.full((rest,) + x.shape[1:], np.inf), parts[-1]))
                    break
                y = final
        finally:
            if spinner is not None:
                spinner.close()
            if bar is not None:
                bar.close()
        ys = jax.tree.map(lambda *xs: jnp.asarray(np.concatenate(xs)), *parts)
        return ys, result, jnp.asarray(steps)


def _segments(t1: float, dt: float, ts: np.ndarray, k: int):
    """Cut [0, t1] into ``k`` pieces at step boundaries of the fixed-step solve, and the output
    times into the piece whose steps hold them; each piece's times are padded (with its end) to
    one size, so every piece runs the same compiled program. Returns (t0, t1, step, ts, n
    valid) per piece.

    diffrax's constant step takes N = ceil(t1 / dt) steps at t_i = t1 i / N; the pieces start
    and end at those t_i (the same float operations) with N_k steps of (b − a) / N_k each, so
    they take the steps of one whole solve (step times equal to rounding)."""
    n_steps = int(math.ceil(t1 / np.nextafter(dt, np.inf)))
    k = max(1, min(k, n_steps // 4))
    if k == 1:
        n = ts.size
        return [(0.0, t1, dt, np.concatenate([ts, np.full(_bucket(n) - n, ts[-1])]), n)]
    idx = sorted({0, n_steps} | {int(round(i * n_steps / k)) for i in range(1, k)})
    bounds = [t1 * (float(i) / float(n_steps)) for i in idx]
    bounds[-1] = t1
    pieces = []
    for i in range(len(idx) - 1):
        a, b = bounds[i], bounds[i + 1]
        sel = (ts <= b) & ((ts > a) if i > 0 else (ts >= a))
        pieces.append((a, b, (b - a) / (idx[i + 1] - idx[i]), ts[sel]))
    size = _bucket(max(p[3].size for p in pieces) or 1)
    return [(a, b, h, np.concatenate([x, np.full(size - x.size, b)]), x.size)
            for a, b, h, x in pieces]


@contextlib.contextmanager
def _checked_on_host():
    """Trace the solve with equinox's runtime checks turned into NaNs instead of host callbacks.

    diffrax checks its arguments inside the compiled program (t0 <= t1, ts increasing and
    within [t0, t1]) with ``eqx.error_if``, which compiles to a host callback; JAX never writes
    a program with host callbacks to its persistent cache. :func:`simulate` checks those
    arguments on the host before an eager solve, so while it traces one it sets equinox's
    ``EQX_ON_ERROR`` mode to "nan" (a failed check makes the state NaN: the run then ends with
    the non-finite result code and its message, never silently). Other code in the process
    keeps its own mode; a missing private attribute (a newer equinox) leaves it unchanged."""
    try:
        from equinox import _errors
    except ImportError:  # pragma: no cover
        yield
        return
    old = getattr(_errors, "EQX_ON_ERROR", None)
    if old != "raise":
        yield
        return
    _errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        _errors.EQX_ON_ERROR = old


@dataclasses.dataclass(frozen=True)
class _Selected:
    """``base`` restricted to ``names``. Compared by value, so a repeated selection hits
    diffrax's compilation cache (a new closure per call would not)."""

    base: object
    names: tuple

    def __call__(self, t, y, args):
        out = self.base(t, y, args)
        return {n: out[n] for n in self.names}


def _select(channels_fn, names, y0, args):
    """``channels_fn`` restricted to ``names`` (an unknown name is an error that lists the
    available ones)."""
    names = (names,) if isinstance(names, str) else tuple(names)
    known = jax.eval_shape(channels_fn, 0.0, y0, args).keys()
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ValueError(f"simulate: channels {unknown or names!r} unknown or empty; "
                         f"available: {', '.join(sorted(known))}")
    return _Selected(channels_fn, names)


def _raise_if_failed(res: Result) -> Result:
    if isinstance(res.result._value, jax.core.Tracer):
        # under jit: diffrax-style runtime error with the reason of this result code
        names = list(_MESSAGES)
        code = res.result._value
        index = jnp.zeros((), jnp.int32)
        for i, name in enumerate(names):
            index = jnp.where(code == getattr(diffrax.RESULTS, name)._value, i, index)
        msgs = ["jaxdrill.simulate failed: " + _MESSAGES[n] for n in names]
        ch = eqx.branched_error_if(res.channels, res.result != diffrax.RESULTS.successful,
                                   index, msgs)
        return eqx.tree_at(lambda r: r.channels, res, ch)
    if not bool(jnp.all(res.ok)):
        raise SolveError(f"jaxdrill.simulate failed: {res.message}")
    return res
