"""Linear model predictive drive control with OSQP: one sparse QP, built once, re-solved.

The problem
-----------
Each axis ``i`` is a discrete linear model at the MPC rate (:class:`AxisModel`),
``x+ = A x + B u + Bd d`` with outputs ``angle = c_angle x`` and ``speed = c_speed x``.
The reference (known ahead for harmonic seas: :class:`Preview`) gives the angle, rate and
acceleration at every horizon sample; a *tracking map* turns them (and the observer's
disturbance estimate ``d``) into the state ``x_ref`` and the feedforward torque ``u_ff`` of
exact tracking (:func:`tracking_map`). The QP is written in deviations from them,
``x~ = x - x_ref``, ``u~ = u - u_ff``::

    min  sum_k (c_angle x~_k / e_angle)^2 + (c_speed x~_k / e_speed)^2 + (u~_k / e_torque)^2
         + x~_N' P x~_N  + slack terms
    s.t. x~_{k+1} = A x~_k + B u~_k + r_k        (r_k: the reference's own model residual)
         |u_k| <= u_max,  |speed_k| <= v_max     (hard)
         |u_k - u_{k-1}| <= du_max dt            (hard, optional)
         |angle error_k| <= e_soft + s_k, s_k>=0 (soft, optional)

``P`` solves the discrete Riccati equation of the same weights, so with the constraints
inactive the first move is the infinite-horizon LQ law, whatever ``N``. Every variable is
divided by its acceptable size (Bryson's rule: the weights' own scales), so the scaled
problem is O(1). In deviation form the cost is fixed: from one sample to the next only the
bounds ``l, u`` change (initial state, residuals, limits shifted by the feedforward), and
when the azimuth inertia ``J_az(el)`` moves the dynamics blocks and the terminal block are
written into ``A`` and ``P`` *in place* (``Ax_idx``, ``Px_idx``): no rebuild. The previous
solution, shifted by one sample, warm-starts OSQP.

That sparse QP (:class:`MpcQP`) is the definition. By default it is solved in condensed form
(:class:`CondensedQP`): the states eliminated per axis, the ``N`` moves (and slacks) left,
``q``, ``l``, ``u`` and the feedforward written by one product per sample; two OSQP
iterations instead of four in steady tracking, a smaller KKT system (benchmarks/mpc.py).

The disturbance along the horizon may vary per sample: the observer's estimate plus a
modelled torque (the friction model at the reference, ``disturbance_model``), which the
observer also takes as a known input.

A failed solve (infeasible, or stopped early without meeting the constraints) never stops a
simulation: the controller applies the previous plan shifted by the samples since it was
computed, and after ``N`` failed samples in a row hands over to a fallback controller (the
classical cascade, or the saturated LQ law when none is given); an iterate stopped early
that meets the constraints is applied. :class:`MpcStats` counts every case.

Both axes live in one block-diagonal QP (one OSQP call per sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ...config.errors import DesignError
from ...config.schema import Design
from ..base import Controller, Measurement
from .common import _SOLVED, MpcStats, Plan, Preview, _cpu, _ModelCache, _now, _resolve_fallback
from .condensed import CondensedQP
from .model import (
    AxisLimits,
    ModelFn,
    Observer,
    Weights,
    _AxisData,
    design_model_fn,
    design_weights_limits,
    friction_model,
    mpc_period,
    mpc_settings,
    observer_noise,
)
from .qp import MpcQP

__all__ = [
    "LinearMPC",
    "make_mpc",
]


class LinearMPC(_ModelCache, Controller):
    """Two-axis linear MPC (OSQP) with a disturbance observer, behind the controller interface.

    Parameters
    ----------
    model_fn
        ``model_fn(axis_index, el) -> AxisModel`` at the MPC rate (axis 0 azimuth, 1
        elevation; ``el`` in rad, used by the azimuth for ``J_az(el)``).
    weights, limits
        Per axis.
    N
        Horizon (MPC samples).
    dt_mpc
        MPC sample period (s), a whole multiple of ``dt``.
    dt
        Drive sample period (s): :meth:`step` is called at this rate and holds the torque
        between MPC samples.
    preview
        The reference ahead (:class:`Preview`); ``None``: extrapolate the measured reference
        at constant acceleration.
    sigma_d, sigma_y
        Observer tuning per axis: disturbance random-walk step per MPC sample (N m) and
        angle noise (rad).
    el_step
        Elevation quantum (rad) at which the azimuth model is re-evaluated.
    el0
        Elevation (rad) of the initial azimuth model.
    fallback
        Controller run after ``N`` failed samples in a row (reset when it takes over);
        ``None``: the saturated LQ law.
    eps, max_iter
        OSQP settings.
    timing
        Record the time of every solve (``stats.solve_s``).
    delay
        Measurement delay (s) of the encoder angles; the reference in the measurement is
        taken as current (as the simulator gives it).
    form
        ``"condensed"`` (:class:`CondensedQP`, the moves only) or ``"sparse"``
        (:class:`MpcQP`, states and moves): the same QP, solved in either form.
    disturbance_model
        ``f(angles, rates) -> torques``, each ``(N+1, n_axes)``: a modelled disturbance
        torque (N m) along the reference over the horizon (e.g. minus the friction model, so
        that a velocity reversal ahead is planned for). It is a known input of the observer,
        whose random walk then estimates only the rest. ``None``: none.
    """

    name = "mpc"

    def __init__(
        self,
        model_fn: ModelFn,
        weights: Sequence[Weights],
        limits: Sequence[AxisLimits],
        N: int,
        dt_mpc: float,
        dt: float,
        *,
        preview: Preview | None = None,
        sigma_d: Sequence[float] = (1.0, 1.0),
        sigma_y: Sequence[float] = (1e-7, 1e-7),
        el_step: float = math.radians(0.5),
        el0: float = 0.0,
        fallback: Controller | None = None,
        eps: float = 1e-3,
        max_iter: int = 200,
        timing: bool = True,
        delay: float = 0.0,
        form: str = "condensed",
        disturbance_model: Callable[[NDArray, NDArray], NDArray] | None = None,
    ) -> None:
        if form not in ("condensed", "sparse"):
            raise DesignError(f"mpc: qp_form = {form!r}: expected 'condensed' or 'sparse'")
        self.form = form
        self.disturbance_model = disturbance_model
        self.delay = delay
        ratio = dt_mpc / dt
        self.decim = int(round(ratio))
        if self.decim < 1 or abs(ratio - self.decim) > 1e-6 * ratio:
            raise DesignError(f"mpc: MPC period {dt_mpc:g} s is not a whole multiple of the drive period {dt:g} s")
        self.dt = dt
        self.dt_mpc = dt_mpc
        self.N = N
        self.model_fn = model_fn
        self.weights = list(weights)
        self.limits = list(limits)
        self.sigma_d = list(sigma_d)
        self.sigma_y = list(sigma_y)
        self.el_step = el_step
        self.fallback = fallback
        self.timing = timing
        self._cache: dict[tuple[int, int], _AxisData] = {}
        self._take_preview(preview, "mpc")
        self._el_key0 = self._key(el0)
        axes = [self._axis(0, self._el_key0), self._axis(1, 0)]
        qp_cls = CondensedQP if form == "condensed" else MpcQP
        self.qp = qp_cls(axes, self.weights, self.limits, N, eps=eps, max_iter=max_iter)
        self.stats = MpcStats()
        for key in sorted({k for (i, k) in self._cache if i == 0}):  # assemble each model's QP data once
            self._set_axis0(key)
        self._tlim = np.array([lim.torque for lim in self.limits])
        self._dlim = np.array([lim.torque_rate * dt_mpc for lim in self.limits]) if self.qp.rate else None
        self.reset()

    # ------------------------------------------------------------ model cache: _ModelCache

    def _set_axis0(self, key: int) -> None:
        ad = self._axis(0, key)
        self._el_key = key
        if ad is self.qp.axes[0]:
            return
        if self.qp.update_axis(0, ad):
            self.stats.updates += 1
        else:
            self.stats.rebuilds += 1
        self._observer_matrices()

    def _observer_matrices(self) -> None:
        self.qp.set_maps()
        if getattr(self, "observer", None) is None:
            self.observer = Observer(self.qp.axes)
        else:
            self.observer.set_axes(self.qp.axes)

    def reset(self) -> None:
        self._k = 0
        self.stats = MpcStats()
        self._el_key = self._el_key0
        if self.qp.axes[0] is not self._axis(0, self._el_key0):
            self.qp.update_axis(0, self._axis(0, self._el_key0))
        self._observer_matrices()
        self.observer.reset()
        self._u = np.zeros(2)  # torque applied over the current MPC sample
        self._dk0: NDArray | None = None  # modelled disturbance over the current MPC sample
        self._plan: NDArray | None = None  # (N, 2) absolute torques of the last good plan
        self._plan_age = 0
        self._in_fallback = False
        self.last: Plan | None = None
        self.qp._x_ws[:] = 0.0
        self.qp._y_ws[:] = 0.0
        # OSQP adapts rho (and refactors) during a run: a new solver for every run, so that a
        # run after reset() is bit for bit the run of a new controller
        self.qp.setup_osqp()

    def prepare_elevations(self, el_lo: float, el_hi: float) -> int:
        """Derive now the azimuth models of every elevation bucket in ``[el_lo, el_hi]`` (rad)
        and their condensed QP data (both cached per bucket, pure functions of the model):
        processes forked afterwards (the grid's points) inherit them instead of each deriving
        the same ones again. The controller's state is not touched. Returns the buckets."""
        cond = getattr(self.qp, "condensed", None)
        keys = range(self._key(el_lo), self._key(el_hi) + 1)
        for key in keys:
            ad = self._axis(0, key)
            if cond is not None:
                cond(0, ad)
        return len(keys)

    # ------------------------------------------------------------ one solve
    def plan(self, w: NDArray, xhat: NDArray, dhat: NDArray, u_prev: NDArray | None = None) -> Plan:
        """Solve for the state estimate ``xhat`` (``(n_total,)``, SI, absolute, axes
        stacked) and disturbance torques ``dhat`` (N m; ``(n_axes,)`` held over the horizon
        or ``(N+1, n_axes)``) with the reference window ``w`` (layout of
        :meth:`Preview.window`, ``N+1`` rows). Returns the :class:`Plan`."""
        qp = self.qp
        uff = qp.set_bounds(w, xhat * qp.inv_sx, dhat, u_prev)
        z, status, iters = qp.solve()
        u = uff + qp.torques(z)
        return Plan(u=u.T, z=z, status=status, iters=iters, ok=qp.usable)

    # ------------------------------------------------------------ controller interface
    def step(self, m: Measurement) -> NDArray[np.float64]:
        held = self._between_solves(m)
        if held is not None:
            return held
        if self.timing:
            t0, c0 = _now(), _cpu()
        key = self._key(float(m.angle[1]))
        if key != self._el_key:
            self._set_axis0(key)
        w = self.window(m)
        xs, ds = self.observer.update(m.angle, self._u, w[0], self._dk0)
        if self.disturbance_model is not None:
            dk = self.disturbance_model(w[:, 0::3], w[:, 1::3])
            self._dk0 = dk[0]
            ds = ds + dk  # (N+1, n_axes): the estimate plus the model along the horizon
        p = self.plan(w, xs, ds, self._u)
        self.last = p
        st = self.stats
        st.solves += 1
        st.iters.append(p.iters)
        if p.ok and p.status not in _SOLVED:
            st.early += 1
        u = self._next_move(p.ok, p.status, p.u, m, xs, ds if ds.ndim == 1 else ds[0])
        if self._dlim is not None:  # the hardware limits hold on every path (shifted, fallback)
            u = np.minimum(np.maximum(u, self._u - self._dlim), self._u + self._dlim)
        np.minimum(np.maximum(u, -self._tlim), self._tlim, out=self._u)
        if self.timing:
            st.solve_s.append(_now() - t0)
            st.solve_cpu_s.append(_cpu() - c0)
        return self._u.copy()

    def _fallback_axes(self) -> list[tuple[_AxisData, slice]]:
        return [(ad, slice(self.qp.off[i], self.qp.off[i + 1])) for i, ad in enumerate(self.qp.axes)]


def make_mpc(
    design: Design,
    preview: Preview | None = None,
    *,
    fallback: Controller | None = None,
    variable_inertia: bool = True,
    horizon: int | None = None,
    el0: float | None = None,
    timing: bool = True,
    current_loop: bool = True,
    form: str | None = None,
) -> LinearMPC:
    """The linear MPC of a design (``[controller.mpc]``, ``[drive]``, the plant models).

    Parameters
    ----------
    design
        The design.
    preview
        The reference ahead; ``None``: constant-acceleration extrapolation.
    fallback
        Controller used after ``N`` failed solves in a row (the classical cascade).
    variable_inertia
        Schedule the azimuth model on ``J_az(el)`` (``False``: ``J_az0``).
    horizon
        Override ``[controller.mpc] horizon``.
    el0
        Elevation (rad) of the initial azimuth model (default: the preview's first sample).
    timing
        Record per-solve times.
    current_loop
        Model the current loop's lag (``[drive.*] current_loop_bandwidth_hz``).
    form
        Override ``[controller.mpc] qp_form`` (``"condensed"`` or ``"sparse"``).

    The encoder delay (``[drive.*] delay_s``, whole drive samples as the simulator applies it)
    is compensated in the observer.
    """
    s = mpc_settings(design)
    dt, decim = mpc_period(design, s)
    dt_mpc = dt * decim
    w, lims = design_weights_limits(design, s)
    sig_d, sig_y, delay = observer_noise(design, s, dt_mpc)
    if el0 is None:
        el0 = float(preview.angle[1, 0]) if preview is not None else 0.0
    return LinearMPC(
        design_model_fn(design, dt_mpc, variable_inertia=variable_inertia, current_loop=current_loop),
        w,
        lims,
        s.horizon if horizon is None else horizon,
        dt_mpc,
        dt,
        preview=preview,
        sigma_d=sig_d,
        sigma_y=sig_y,
        el_step=math.radians(s.el_update_deg),
        el0=el0,
        fallback=fallback,
        eps=s.osqp_eps,
        max_iter=s.osqp_max_iter,
        timing=timing,
        delay=delay,
        form=s.qp_form if form is None else form,
        disturbance_model=friction_model(design, s) if s.friction_feedforward else None,
    )


def _mpc_factory(design: Design, *, preview: Preview | None = None, fallback: Controller | str | None = "cascade", **kw) -> LinearMPC:
    """Registry entry ``"mpc"``: :func:`make_mpc`; ``fallback`` a controller, a registered
    name (default the design's cascade, when it can be made) or ``None`` (the LQ law)."""
    return make_mpc(design, preview, fallback=_resolve_fallback(design, fallback), **kw)
