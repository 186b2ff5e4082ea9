"""The controller as linear state spaces, minimal, per axis and schedule elevation; ``controller.mat``.

What is linearised
------------------
The cascade's one symbolic update (:meth:`seadrive.controllers.cascade.runtime.CascadeController.symbolic`)
is differentiated exactly (CasADi Jacobians) at rest at deck azimuth 0 and the schedule
elevation ``el``: encoder angles on the reference, all rates zero, the first sample past
(``started = 1``). At rest the torque is far from its limit (the limit drops out) and the
gain schedule is frozen at ``el`` (its derivative multiplies states that are zero at rest).
Two systems per axis and elevation:

* ``feedback``: encoder angle of the axis (rad) -> torque command (N m), ``tau = G th``
  (``G = -K`` of :mod:`seadrive.controllers.cascade.loops`): the part that sets the margins;
* ``full``: the angle, the reference angle, rate and acceleration of the axis and the three
  gyro rates -> torque: every linear path, the feed-forward included.

The friction feed-forward is a static nonlinear function of the reference (a ``tanh`` of the
reference rate, steep at zero speed): it is left out of the linearisation (the update is
differentiated with it switched off) and given as its formula and parameters in
``controller.json`` / ``EXPORT.md``. The gyro feed-forward of the elevation axis turns with
the azimuth (``u_el`` depends on ``az``); the ``full`` systems hold it at azimuth 0.

Minimal realisation (exact)
---------------------------
The Jacobians have the whole controller's state (both axes, the shared gyro filter, delay
lines): most of it is uncontrollable from, or unobservable at, one axis' channels.
:func:`minimal_realization` removes exactly those parts by an orthogonal Kalman
decomposition (block-Krylov bases of the controllable subspace and of the observable one,
after an exact reduction by the nonzero pattern, a diagonal balancing, and a split of ``A``
into its modes near ``z = 0`` and the rest; see :func:`minimal_realization`). The result is
checked against the full Jacobian system: its first ``2 n + 2`` Markov parameters agree to
1e-12 of their peak (:func:`response_error`; equal Markov parameters up to ``2 n`` mean the
same transfer function) and its frequency response above 0.01 Hz to 1e-7
(:func:`frequency_error`). On tushev2015 the feedback part has 7 states at every elevation,
the degree of ``K(z)`` of :func:`seadrive.controllers.cascade.loops.controller_polys` after its exact
cancellations at ``z = 0``. No truncation of
weak but present dynamics is made.
"""

from __future__ import annotations

import dataclasses
import io
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FULL_INPUTS",
    "linear_controller",
    "minimal_realization",
    "response_error",
    "frequency_error",
    "controller_state_spaces",
    "plant_family",
    "mat_document",
    "mat_bytes",
]

#: Inputs of the ``full`` systems (``{ax}`` = ``az`` or ``el``), SI units in the names.
FULL_INPUTS = ("angle_rad", "ref_rad", "ref_rate_rad_s", "ref_accel_rad_s2", "gyro_p_rad_s", "gyro_q_rad_s",
               "gyro_r_rad_s")


def _y_index(k: int) -> list[int]:
    """Indices in Y_LAYOUT of the ``full`` inputs of axis ``k`` (0 azimuth, 1 elevation)."""
    from ..base import Y_LAYOUT

    tag = ("az", "el")[k]
    return [Y_LAYOUT.index(n) for n in (tag, f"ref_{tag}", f"ref_{tag}_rate", f"ref_{tag}_accel", "p", "q", "r")]


def linear_controller(ctl, axis: str, el: float, az: float = 0.0):
    """The cascade's update differentiated at rest at ``(az, el)`` (rad), friction feed-forward
    off (see the module docstring).

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController`.
    axis
        ``"azimuth"`` or ``"elevation"``.
    el, az
        The operating point (rad): schedule elevation, deck azimuth.

    Returns
    -------
    control.StateSpace
        Discrete (``dt``), all controller states, inputs :data:`FULL_INPUTS` of the axis,
        output the axis' torque command (N m). Not minimal.
    """
    if axis not in ("azimuth", "elevation"):
        raise ValueError(f"axis {axis!r}: expected 'azimuth' or 'elevation'")
    k = 0 if axis == "azimuth" else 1
    lin = _without_friction(ctl)
    x0 = np.zeros(lin.n_state)
    x0[-1] = 1.0  # started
    # at rest: each axis' previous encoder angles hold its angle
    for j, ang in enumerate((az, el)):
        start = 0 if j == 0 else lin.n_axis[0]
        x0[start] = x0[start + 1] = ang
    return jacobian_system(lin.symbolic(), k, x0, az, el, lin.dt)


def jacobian_function(fn, k: int):
    """``casadi.Function("lin", [x, y], [dx_next/dx, dx_next/dv, du_k/dx, du_k/dv])`` of the update
    ``fn = (x, y) -> (x_next, u)``, ``v`` the :data:`FULL_INPUTS` of axis ``k``."""
    import casadi as ca

    from ..base import N_Y

    x = ca.SX.sym("x", fn.size1_in(0))
    y = ca.SX.sym("y", N_Y)
    xn, u = fn(x, y)
    ys = ca.vertcat(*[y[i] for i in _y_index(k)])
    return ca.Function("lin", [x, y], [ca.jacobian(xn, x), ca.jacobian(xn, ys), ca.jacobian(u[k], x),
                                       ca.jacobian(u[k], ys)])


def jacobian_system(fn, k: int, x0: NDArray[np.float64], az: float, el: float, dt: float):
    """The update ``fn = (x, y) -> (x_next, u)`` differentiated exactly (CasADi) at the state
    ``x0`` and the measurement at rest at ``(az, el)`` (rad; encoder angles on the reference,
    rates zero): ``control.StateSpace`` (period ``dt``, all states) from the :data:`FULL_INPUTS`
    of axis ``k`` (0 azimuth, 1 elevation) to its torque ``u[k]`` (N m). ``fn`` may also be
    :func:`jacobian_function`'s result for axis ``k`` (built once for many operating points)."""
    import control

    from ..base import N_Y, Y_LAYOUT

    jac = fn if fn.name() == "lin" else jacobian_function(fn, k)
    y0 = np.zeros(N_Y)
    y0[Y_LAYOUT.index("az")] = y0[Y_LAYOUT.index("ref_az")] = az
    y0[Y_LAYOUT.index("el")] = y0[Y_LAYOUT.index("ref_el")] = el
    a, b, c, d = (np.asarray(v, float) for v in jac(x0, y0))
    return control.ss(a, b, c, d, dt)


def _without_friction(ctl):
    """A shallow copy of the controller whose update has no friction feed-forward."""
    import copy

    c = copy.copy(ctl)
    c.spec = dataclasses.replace(ctl.spec, friction_feedforward=False)
    c._fn = None
    return c


def _krylov_basis(a: NDArray, b: NDArray, tol: float) -> NDArray:
    """Orthonormal basis of ``span{b, a b, a^2 b, ...}`` (block Arnoldi, twice orthogonalised)."""
    n = a.shape[0]
    v = np.zeros((n, 0))
    w = b
    while v.shape[1] < n and w.shape[1]:
        for _ in range(2):
            w = w - v @ (v.T @ w)
        u, s, _ = np.linalg.svd(w, full_matrices=False)
        r = int(np.sum(s > tol))
        if r == 0:
            break
        vn = u[:, :r]
        v = np.hstack([v, vn])
        w = a @ vn
    return v


def _pattern_reduction(a: NDArray, b: NDArray, c: NDArray) -> NDArray[np.bool_]:
    """States reachable from an input and reaching an output through the *nonzero entries*
    of ``A, B, C`` (a graph search: exact, no tolerance)."""
    n = a.shape[0]
    nz = a != 0

    def closure(seed: NDArray[np.bool_], step) -> NDArray[np.bool_]:
        reach = seed.copy()
        while True:
            new = reach | step(reach)
            if (new == reach).all():
                return reach
            reach = new

    fwd = closure((b != 0).any(axis=1), lambda r: nz[:, r].any(axis=1))  # x_i <- x_j for a_ij != 0
    bwd = closure((c != 0).any(axis=0), lambda r: nz[r, :].any(axis=0))
    return fwd & bwd if n else np.zeros(0, bool)


def _reduce(a: NDArray, b: NDArray, c: NDArray, rtol: float) -> tuple[NDArray, NDArray, NDArray]:
    """Controllable, then observable part (orthonormal Krylov bases), rank tolerance ``rtol``
    relative to ``max(1, |A|)`` on unit-norm inputs and outputs."""
    if a.shape[0] == 0:
        return a, b, c
    bn = np.linalg.norm(b, axis=0)
    cn = np.linalg.norm(c, axis=1)
    tol = rtol * max(1.0, float(np.linalg.norm(a, 2)))
    vc = _krylov_basis(a, b / np.where(bn > 0, bn, 1.0), tol)
    a, b, c = vc.T @ a @ vc, vc.T @ b, c @ vc
    vo = _krylov_basis(a.T, (c / np.where(cn > 0, cn, 1.0)[:, None]).T, tol)
    return vo.T @ a @ vo, vo.T @ b, c @ vo


def _spectral_split(a: NDArray) -> float | None:
    """A radius separating the eigenvalues near ``z = 0`` (delay lines, fast filters) from the
    rest by a gap of at least 10x in modulus (the outermost such gap below 0.5), or ``None``."""
    mag = np.sort(np.abs(np.linalg.eigvals(a)))
    at = None
    for lo, hi in zip(mag[:-1], mag[1:], strict=True):
        if hi > 0.5:
            break
        if hi >= 10.0 * lo:  # the outermost such gap: the whole cluster around 0 on the inside
            at = float(np.sqrt(max(lo, 1e-300) * hi))
    return at


def minimal_realization(sys, rtol: float = 1e-10):
    """The minimal realisation of a discrete state space, exactly (no truncation).

    1. States that no input reaches or that reach no output through the nonzero entries of
       ``A, B, C`` are dropped (a graph search: exact).
    2. ``A`` is split (ordered real Schur form, then a Sylvester equation) into the modes near
       ``z = 0`` (delay lines, whose exact pole-zero cancellations at ``z = 0`` make the
       realisation non-minimal) and the rest, separated by a gap of at least 10x in modulus
       (:func:`_spectral_split`); McMillan degrees of parts with disjoint spectra add.
    3. Each part loses its uncontrollable and unobservable directions (orthonormal block-Krylov
       bases, rank tolerance ``rtol``). Kept apart, the fast part's rank decisions are clear
       (its Krylov residuals are either rounding or of the size of its poles) and the slow
       part, with its double pole at ``z = 1`` (two integrators) whose Krylov vectors are
       nearly parallel, is not truncated by a tolerance that cannot tell its directions apart.

    When steps 2 and 3 remove nothing, the system of step 1 is returned as it is (a subset of
    the original states, untransformed: the least rounding).

    Parameters
    ----------
    sys
        ``control.StateSpace`` (discrete).
    rtol
        Relative rank tolerance.

    Returns
    -------
    control.StateSpace
        The same input-output map; input and output names kept.
    """
    import control
    import scipy.linalg

    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    keep = _pattern_reduction(a, b, c)
    a, b, c = a[np.ix_(keep, keep)], b[keep], c[:, keep]
    selected = control.ss(a, b, c, d, sys.dt, inputs=sys.input_labels, outputs=sys.output_labels)
    if a.shape[0]:  # diagonal balancing (a similarity): the states' scales differ by orders of magnitude
        _, (scale, _perm) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
        a = a * (1.0 / scale)[:, None] * scale[None, :]
        b = b / scale[:, None]
        c = c * scale[None, :]
    parts = []
    split = _spectral_split(a) if a.shape[0] > 1 else None
    if split is None:
        parts.append(_reduce(a, b, c, rtol))
    else:
        t, q, nf = scipy.linalg.schur(a, output="real", sort=lambda re, im: abs(complex(re, im)) < split)
        t11, t12, t22 = t[:nf, :nf], t[:nf, nf:], t[nf:, nf:]
        x = scipy.linalg.solve_sylvester(t11, -t22, -t12)  # T11 X - X T22 = -T12
        n = a.shape[0]
        s_inv = np.eye(n)
        s_inv[:nf, nf:] = -x
        s_mat = np.eye(n)
        s_mat[:nf, nf:] = x
        bq, cq = s_inv @ q.T @ b, c @ q @ s_mat
        parts.append(_reduce(t11, bq[:nf], cq[:, :nf], rtol))
        parts.append(_reduce(t22, bq[nf:], cq[:, nf:], rtol))
    am = scipy.linalg.block_diag(*[p[0] for p in parts]) if parts else np.zeros((0, 0))
    bm = np.vstack([p[1] for p in parts])
    cm = np.hstack([p[2] for p in parts])
    if am.shape[0] == selected.nstates:  # step 1 alone was minimal: its states, untransformed (no rounding)
        return selected
    return control.ss(am, bm, cm, d, sys.dt, inputs=sys.input_labels, outputs=sys.output_labels)


def response_error(full, red, n_markov: int | None = None) -> float:
    """Max difference of the Markov parameters ``D, C B, C A B, ...`` (the impulse response) of
    two discrete systems over the first ``n_markov`` samples (default ``2 n + 2``, ``n`` the
    larger order), per channel relative to the largest of ``full``'s in that channel.

    Two realisations of order at most ``n`` whose first ``2 n`` Markov parameters agree have the
    same transfer function (the Hankel matrix determines it), so a value at rounding level
    shows the reduction exact.

    Parameters
    ----------
    full, red
        The two discrete ``control.StateSpace`` (same inputs and outputs).
    n_markov
        Samples of the impulse response compared.
    """
    n = n_markov if n_markov is not None else 2 * max(full.nstates, red.nstates) + 2
    hf, hr = _markov(full, n), _markov(red, n)
    peak = np.max(np.abs(hf), axis=0)
    peak = np.where(peak > 0, peak, 1.0)
    return float(np.max(np.abs(hf - hr) / peak))


def frequency_error(full, red, f_min_hz: float = 0.01, n: int = 300) -> float:
    """Max ``|H_full - H_red|`` over a log grid from ``f_min_hz`` to 0.999 Nyquist, per channel
    relative to that channel's peak ``|H_full|`` on the grid.

    Below ~0.01 Hz no realisation is accurate in double precision: with two integrators (a
    double pole at ``z = 1``) the response at 1e-4 Hz moves with the last bit of ``A``.

    Parameters
    ----------
    full, red
        The two discrete ``control.StateSpace``.
    f_min_hz
        Lowest frequency of the grid (Hz).
    n
        Points of the grid.
    """
    dt = full.dt
    z = np.exp(2j * np.pi * np.logspace(math.log10(f_min_hz), math.log10(0.999 / (2 * dt)), n) * dt)
    h0 = np.stack([_resp(full, zi) for zi in z])
    h1 = np.stack([_resp(red, zi) for zi in z])
    peak = np.max(np.abs(h0), axis=0)
    peak = np.where(peak > 0, peak, 1.0)
    return float(np.max(np.abs(h0 - h1) / peak))


def _markov(sys, n: int) -> NDArray[np.float64]:
    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    out = [d]
    x = b
    for _ in range(n - 1):
        out.append(c @ x)
        x = a @ x
    return np.stack(out)


def _resp(sys, z: complex) -> NDArray[np.complex128]:
    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    if a.shape[0] == 0:
        return d.astype(complex)
    return c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b) + d


def controller_state_spaces(ctl, *, markov_tol: float = 1e-12, frequency_tol: float = 1e-7,
                            grids: dict[str, NDArray[np.float64]] | None = None, linearize=None) -> dict[str, Any]:
    """Per axis and schedule elevation the minimal ``feedback`` and ``full`` systems.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController` (or another
        symbolic controller with ``linearize`` and ``grids``).
    markov_tol, frequency_tol
        Largest relative difference of the Markov parameters / the frequency response (above
        0.01 Hz) between a minimal system and the Jacobian system it came from.
    grids
        Per axis the elevations (rad); default the cascade's schedule grids.
    linearize
        ``linearize(ctl, axis, el)``: the Jacobian system of :func:`linear_controller`'s form;
        default :func:`linear_controller`.

    Returns
    -------
    dict
        ``{axis: {"el": grid (rad), "feedback": [StateSpace], "full": [StateSpace],
        "orders": {"jacobian": n, "feedback": [...], "full": [...]}, "markov_error": max,
        "frequency_error": max}}``.

    Raises
    ------
    RuntimeError
        A minimal system's Markov parameters or frequency response (above 0.01 Hz) differ from
        the full Jacobian system's by more than ``markov_tol`` / ``frequency_tol`` (relative):
        the reduction would not be exact.
    """
    out: dict[str, Any] = {}
    if grids is None:
        grids = {ad.axis: np.asarray(ad.el, float) for ad in ctl.cascade.axes()}
    lin = linear_controller if linearize is None else linearize
    for k, axis in enumerate(("azimuth", "elevation")):
        tag = ("az", "el")[k]
        fb, fu = [], []
        worst_m = worst_f = 0.0
        for el in np.asarray(grids[axis], float):
            raw = _named(lin(ctl, axis, float(el)), [f"{tag}_{n}" for n in FULL_INPUTS],
                         [f"torque_{tag}_nm"])
            pair = []
            for r in (raw[:, 0], raw):
                m = minimal_realization(r)
                em, ef = response_error(r, m), frequency_error(r, m)
                if em > markov_tol or ef > frequency_tol:
                    raise RuntimeError(f"{axis} at EL {math.degrees(el):g} deg: the minimal realisation is off "
                                       f"(Markov {em:.2g}, frequency response {ef:.2g})")
                worst_m, worst_f = max(worst_m, em), max(worst_f, ef)
                pair.append(m)
            fb.append(pair[0])
            fu.append(pair[1])
        out[axis] = {"el": np.asarray(grids[axis], float), "feedback": fb, "full": fu,
                     "orders": {"jacobian": ctl.n_state, "feedback": [s.nstates for s in fb],
                                "full": [s.nstates for s in fu]},
                     "markov_error": worst_m, "frequency_error": worst_f}
    return out


def _named(sys, inputs: list[str], outputs: list[str]):
    import control

    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=inputs, outputs=outputs)


def plant_family(design, grid: NDArray[np.float64]) -> dict[str, list]:
    """Per axis the design's discrete plant at every grid elevation: torque command (N m) ->
    *measured* load angle (rad), ZOH, current loop and measurement delay included, J_az of the
    elevation (:func:`seadrive.controllers.cascade.synthesis.plant_models`, the model the
    margins are computed on).

    Parameters
    ----------
    design
        The design.
    grid
        Elevations (rad).
    """
    from ..cascade.synthesis import plant_models

    return {axis: [plant_models(design, axis, float(e))[0] for e in grid] for axis in ("azimuth", "elevation")}


def _cell(items: list) -> NDArray:
    arr = np.empty((len(items),), dtype=object)
    for i, v in enumerate(items):
        arr[i] = v
    return arr


def _ss_struct(systems: list, names_in: list[str], names_out: list[str]) -> dict[str, Any]:
    return {
        "A": _cell([np.atleast_2d(np.asarray(s.A, float)) for s in systems]),
        "B": _cell([np.atleast_2d(np.asarray(s.B, float)) for s in systems]),
        "C": _cell([np.atleast_2d(np.asarray(s.C, float)) for s in systems]),
        "D": _cell([np.atleast_2d(np.asarray(s.D, float)) for s in systems]),
        "Ts": float(systems[0].dt),
        "input_names": _cell(list(names_in)),
        "output_names": _cell(list(names_out)),
        "n_states": np.array([s.nstates for s in systems], float),
    }


def mat_document(ctl, spaces: dict[str, Any], plants: dict[str, list], tables: dict[str, Any], *,
                 delay_samples: tuple[int, int] | None = None) -> dict[str, Any]:
    """The content of ``controller.mat`` (MATLAB structs and cell arrays, one cell per schedule
    elevation).

    ``controller.<axis>.feedback`` / ``.full``: minimal controller state spaces (``A, B, C,
    D`` cells, ``Ts``, ``input_names``, ``output_names``); ``plant.<axis>``: the plant family
    on the same grid; ``schedule``: the grid and the gains (``tables["schedule"]``);
    ``definitions``: what each thing is.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController`.
    spaces
        :func:`controller_state_spaces`.
    plants
        :func:`plant_family` on the same grid.
    tables
        ``{"schedule": seadrive.controllers.export.tables.schedule_table(ctl)}``.
    delay_samples
        Measurement delay per axis (samples); default the cascade's ``ctl.m``.
    """
    doc: dict[str, Any] = {"controller": {}, "plant": {}}
    for axis, sp in spaces.items():
        tag = "az" if axis == "azimuth" else "el"
        fb = sp["feedback"]
        doc["controller"][axis] = {
            "el_deg": np.degrees(sp["el"]),
            "feedback": _ss_struct(fb, [f"{tag}_angle_rad"], [f"torque_{tag}_nm"]),
            "full": _ss_struct(sp["full"], [f"{tag}_{n}" for n in FULL_INPUTS], [f"torque_{tag}_nm"]),
        }
        doc["plant"][axis] = {
            "el_deg": np.degrees(sp["el"]),
            **_ss_struct(plants[axis], ["torque_cmd_nm"], [f"{tag}_measured_angle_rad"]),
        }
    sched = tables["schedule"]
    doc["schedule"] = {"el_deg": np.asarray(sched["el_deg"], float),
                       "columns": _cell(list(sched["columns"])),
                       "values": np.asarray(sched["rows"], float)}
    doc["Ts"] = float(ctl.dt)
    doc["delay_samples"] = np.array(ctl.m if delay_samples is None else delay_samples, float)
    doc["torque_max_nm"] = np.array(ctl.torque_max, float)
    doc["definitions"] = {
        "feedback": "tau = G(z) th: encoder angle of the axis (rad, as read, delayed) -> torque command (N m), "
                    "the controller linearised at rest at that schedule elevation; the loop broken at the "
                    "plant input is L = -G P",
        "full": "every linear path: [angle, reference angle, rate, acceleration, gyro p q r] -> torque "
                "(friction feed-forward excluded: a static nonlinearity, see EXPORT.md; the elevation "
                "axis' gyro projection at azimuth 0)",
        "plant": "P(z): torque command (N m) -> measured load angle (rad), ZOH at Ts, current loop and the "
                 "measurement delay included, inertia of that elevation",
        "minimal": "exact minimal realisations (uncontrollable and unobservable parts removed, no truncation)",
    }
    return doc


def mat_bytes(doc: dict[str, Any]) -> bytes:
    """``doc`` as a MATLAB 5 ``.mat`` file (:func:`scipy.io.savemat`, long field names).

    Parameters
    ----------
    doc
        :func:`mat_document`.
    """
    import scipy.io

    buf = io.BytesIO()
    scipy.io.savemat(buf, doc, long_field_names=True, do_compression=True, oned_as="column")
    return buf.getvalue()
