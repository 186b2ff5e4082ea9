"""The :class:`Simulator`: one design and controller, built (and compiled) once, run many times."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from ..config.errors import DesignError
from ..config.schema import Design
from ..io.cache import CacheRefused, code_cache
from .codegen import compile_hold, compile_rollout
from .loop import Backend, LoopSpec, period_function
from .results import SimResult
from .rollout import rollout, rollout_python
from .scenario import Conditions, Scenario

__all__ = [
    "cached_controller",
    "cached_outer_loop",
    "Simulator",
]


#: Modules not on a cascade's synthesis path (the MPCs, the jobs, the report): a change to them
#: does not invalidate a cached cascade.
_NOT_SYNTHESIS = ("seadrive.controllers.mpc.", "seadrive.jobs.", "seadrive.report.", "seadrive.cli", "seadrive.analysis.")


def _code_digest(modules: list[str]) -> str:
    """SHA-256 of the source files of ``modules`` (seadrive modules) and of the numerical
    libraries' versions."""
    import sys
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    for name in modules:
        f = getattr(sys.modules.get(name), "__file__", None)
        h.update(name.encode() + (Path(f).read_bytes() if f else b"?"))
    for dist in ("control", "casadi", "numpy", "scipy"):
        try:
            h.update(f"{dist}={version(dist)}".encode())
        except PackageNotFoundError:
            h.update(f"{dist}=?".encode())
    return h.hexdigest()


def _same_cascade(design: Design, name: str) -> str:
    """``"cascade"`` for ``"cascade_scheduled"`` / ``"cascade_constant"`` when that is the design's
    own ``[controller.cascade] schedule``: the same synthesis (``design_cascade`` of the same
    schedule) makes the same controller, synthesised and cached once under one name."""
    if name not in ("cascade_scheduled", "cascade_constant"):
        return name
    ctl = design.controller
    sched = ctl.cascade.schedule if ctl is not None and ctl.cascade is not None else None
    return "cascade" if sched == name.removeprefix("cascade_") else name


def cached_controller(design: Design, name: str):
    """:func:`seadrive.controllers.registry.make_controller`, the synthesised
    :class:`~seadrive.controllers.base.SymbolicController` kept in the per-user code cache
    (:mod:`seadrive.io.cache`: pickled, read back only after its bytes match the digest this
    user's seadrive stored with them; keyed by the SHA-256 of the design's full ``repr`` and the
    name; with a digest of the
    source of every seadrive module loaded when it was synthesised and of the numerical
    libraries' versions: a change to any of them synthesises again).

    The cascade synthesis takes seconds (it dominates the limiting-term study's nine
    variants); the same design with the same code gives the same controller, so a re-run
    reads it back (the restored controller's CasADi update is the same function, the compiled
    loop the same library). Controllers that are not symbolic (MPC) are built every time, with
    the cached cascade as their fallback.
    """
    import pickle
    import sys

    from ..controllers.base import SymbolicController
    from ..controllers.registry import make_controller

    name = _same_cascade(design, name)
    cache = code_cache()
    material = repr((design, name))
    data = cache.load("controller", material)  # verified against its digest: bytes this user's seadrive wrote
    if data is not None:
        try:
            modules, digest, ctl = pickle.loads(data)
            if isinstance(ctl, SymbolicController) and _code_digest(modules) == digest:
                return ctl
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
            pass
    if name in ("mpc", "nmpc"):  # built every time, but their fallback cascade comes from the cache
        try:
            fallback = cached_controller(design, "cascade")
        except CacheRefused:
            raise
        except DesignError:  # no classical design to fall back on: the MPC's saturated LQ law
            fallback = None
        return make_controller(design, name, fallback=fallback)
    ctl = make_controller(design, name)
    if isinstance(ctl, SymbolicController):
        modules = sorted(m for m in list(sys.modules) if m.startswith("seadrive.") and not m.startswith(_NOT_SYNTHESIS))
        try:
            data = pickle.dumps((modules, _code_digest(modules), ctl))
        except (pickle.PicklingError, TypeError, AttributeError):
            return ctl
        cache.store("controller", material, data)  # a cache that cannot be written costs the next run time
    return ctl


def cached_outer_loop(design: Design, controller) -> dict:
    """The ``[tracker]`` outer loop designed around ``controller``
    (:func:`seadrive.controllers.outer.design_for`): ``{"gain": [g_x, g_y], "design": the
    design.json entry}``, kept as JSON in the per-user code cache (:mod:`seadrive.io.cache`,
    verified before it is read back), keyed by what the design
    depends on (the camera's timing and loop targets, ``[drive]``, ``[mount]``, ``[loads]``,
    ``[controller]``, ``[study]``, the controller's name) and the digest of the outer loop's and
    the cascade's code. A controller passed as an instance must be the design's own for that
    name (its drive loops are what the outer loop is designed on)."""
    import dataclasses as dc
    import json
    import sys

    from ..controllers.outer import design_for

    name = getattr(controller, "name", str(controller))
    # what the design depends on: the camera's timing and the loop targets, the drives' closed loops
    tr = dc.replace(design.require("tracker"), noise_arcsec=0.0, dropout_probability=0.0, seed=0, fov_arcsec=1.0)
    mount = dc.replace(design.mount, elevation_min_deg=None, elevation_max_deg=None, horizon_az_deg=(), horizon_el_deg=())
    material = repr((tr, design.drive, mount, design.loads, design.controller, design.study, name, "outer-loop"))
    mods = sorted(m for m in list(sys.modules)
                  if m.startswith(("seadrive.controllers.outer", "seadrive.plant.camera", "seadrive.controllers.cascade")))
    digest = _code_digest(mods)
    cache = code_cache()
    data = cache.load("outer", material, ".json")  # verified: bytes this user's seadrive wrote
    if data is not None:
        try:
            doc = json.loads(data)
            if doc.get("digest") == digest:
                return _with_noise(doc, design.require("tracker").noise_arcsec)
        except ValueError:
            pass
    od = design_for(design, controller)
    doc = {"digest": digest, "gain": [od.gain["x"], od.gain["y"]], "design": od.to_dict()}
    cache.store("outer", material, json.dumps(doc).encode(), ".json")
    return doc


def _with_noise(doc: dict, noise_arcsec: float) -> dict:
    """A cached outer-loop document with the predicted noise of *this* design's centroid noise:
    the cache key leaves the noise out (the loop does not depend on it), so the stored
    ``noise_rms_arcsec`` is that of whichever design stored it; the per-loop noise gains are
    noise-free and give it back exactly as :meth:`OuterLoopDesign.noise_rms` computes it."""
    import math

    from ..units import ARCSEC

    loops = doc["design"]["loops"]
    worst = [max(lp["noise_gain"] for lp in loops if lp["axis"] == a) for a in ("x", "y")]
    rms = noise_arcsec * ARCSEC * math.hypot(*worst) / ARCSEC
    return {**doc, "design": {**doc["design"], "noise_rms_arcsec": rms}}


class Simulator:
    """The closed loop of one design and controller, built (and compiled) once, run many times.

    Parameters
    ----------
    design
        A design with ``[mount]``, ``[ship]``, ``[loads]``, ``[drive]``.
    controller
        A name known to :func:`seadrive.controllers.registry.make_controller` (default
        ``[controller] default`` or ``"cascade"``), or a :class:`Controller` instance.
    variable_inertia
        Plant with ``J_az(el)`` (default ``[simulation] variable_inertia``).
    friction
        Plant friction model (see :class:`seadrive.plant.nonlinear.NonlinearPlant`).
    substeps, backend
        Override ``[simulation] substeps`` / ``backend``.
    """

    def __init__(
        self,
        design: Design,
        controller=None,
        *,
        variable_inertia: bool | None = None,
        friction: str = "stribeck",
        substeps: int | None = None,
        backend: Backend | None = None,
    ) -> None:
        from ..controllers.base import Controller, SymbolicController
        from ..plant.nonlinear import NonlinearPlant
        from ..plant.sensors import SensorSpec

        sim = design.simulation
        self.design = design
        self.variable_inertia = sim.variable_inertia if variable_inertia is None else variable_inertia
        self.substeps = sim.substeps if substeps is None else substeps
        self.backend: Backend = sim.backend if backend is None else backend
        # the plant and the sensors read only their sections of the design
        drive = design.require("drive")
        self.sensors = SensorSpec.from_drive(drive, source=design.source)
        self.plant = NonlinearPlant.from_sections(design.mount, design.loads, drive, source=design.source,
                                                  variable_inertia=self.variable_inertia, friction=friction)
        if isinstance(controller, Controller):
            self.controller = controller
        else:
            if controller is None:
                ctl = getattr(design, "controller", None)
                controller = ctl.default if ctl is not None else "cascade"
            self.controller = cached_controller(design, controller)
        self.name = getattr(self.controller, "name", str(controller))
        dt = self.sensors.dt
        if abs(getattr(self.controller, "dt", dt) - dt) > 1e-12 * dt:
            raise DesignError(
                f"controller {self.name!r} runs at dt = {self.controller.dt:g} s: expected the drive period {dt:g} s"
            )
        drv = design.require("drive")
        self.torque_limit = (drv.azimuth.torque_max_nm, drv.elevation.torque_max_nm)
        self.symbolic = isinstance(self.controller, SymbolicController)
        if self.symbolic:
            ctrl_fn = self.controller.symbolic()
        else:
            y = ca.SX.sym("y", 11)
            ctrl_fn = ca.Function("none", [ca.SX.sym("c", 0), y], [ca.SX(0, 1), ca.SX.zeros(2)])
        self.spec = LoopSpec(
            f=self.plant.f,
            encoder=self.plant.encoder,
            ctrl=ctrl_fn,
            dt=dt,
            substeps=self.substeps,
            delay_samples=self.sensors.delay_samples,
            encoder_step=self.sensors.encoder_step,
            torque_limit=self.torque_limit,
        )
        self.outer, self.tracker = self._tracker_loop()
        self._fn, self._lib = self._build_loop()

    def _tracker_loop(self) -> tuple[dict | None, object]:
        """With ``[tracker]``: the outer loop designed around this controller (cached) and the
        camera loop it runs (:class:`~seadrive.sim.tracking.TrackerLoop`); ``(None, None)``
        without."""
        design = self.design
        if design.tracker is None:
            return None, None
        from ..plant.camera import CameraSpec
        from .tracking import TrackerLoop, prior_ratio

        outer = cached_outer_loop(design, self.controller)
        tr = design.tracker
        drive = design.goal.los_rms_arcsec or 1.0
        tracker = TrackerLoop(CameraSpec.from_design(design), float(min(outer["gain"])),
                              prior_ratio(design.ins, design.ship.latitude_deg, tr.noise_arcsec, tr.rate_hz, drive))
        return outer, tracker

    def _build_loop(self) -> tuple[ca.Function, object]:
        """The period function (with the camera and the outer loop inside it for a symbolic
        controller with ``[tracker]``) and, for the ``auto``/``c`` backends, its compiled loop (for
        a Python-stepped controller the plant's hold driver); ``None`` when the C build fails
        under ``auto`` (the loop then runs in the CasADi VM)."""
        tracked = self.tracker is not None and self.symbolic
        if tracked:
            from .tracking import compile_tracked, tracked_period_function

            fn = tracked_period_function(self.spec, self.tracker)
        else:
            fn = period_function(self.spec)
        lib = None
        if self.backend in ("auto", "c"):
            try:
                if tracked:
                    lib = compile_tracked(fn, self.spec.n_ext)
                else:
                    lib = compile_rollout(fn, n_ext=self.spec.n_ext) if self.symbolic else compile_hold(self.spec)
            except RuntimeError as exc:
                if self.backend == "c":
                    raise
                warnings.warn(f"{exc}; the closed loop runs in the CasADi VM", RuntimeWarning, stacklevel=3)
        return fn, lib

    # ----------------------------------------------------------------------------------
    def conditions(self, duration_s: float | None = None, seed: int | None = None) -> Conditions:
        """The target-independent inputs of a run (cached for the last ``duration_s``/``seed``).

        Parameters
        ----------
        duration_s
            Length (s); default :meth:`default_duration` (``[simulation] duration_s``, or a star's
            or satellite's own).
        seed
            Seed of the sensors (default ``[simulation] seed``); given explicitly it also
            seeds an irregular sea (else ``[sea] seed``).
        """
        sim = self.design.simulation
        duration = float(self.default_duration() if duration_s is None else duration_s)
        key = (duration, int(sim.seed if seed is None else seed), seed)
        cache = self.__dict__.setdefault("_conditions", {})
        if key not in cache:
            cache.clear()
            cache[key] = Conditions.build(self.design, self.sensors, duration, key[1], seed)
        return cache[key]

    def default_duration(self) -> float:
        """The run's length (s) when none is asked for: a star's or a satellite's ``[target]``
        sets it (a satellite's whole visible pass, see :func:`seadrive.world.targets.from_design`),
        otherwise ``[simulation] duration_s``."""
        tg = self.design.target
        if tg is None or tg.kind == "fixed":
            return float(self.design.simulation.duration_s)
        if "_target_duration" not in self.__dict__:
            from ..world.targets import from_design

            self._target_duration = float(from_design(self.design)[1])
        return self._target_duration

    def scenario(self, target=None, duration_s: float | None = None, seed: int | None = None,
                 label: str = "") -> Scenario:
        """The :class:`~seadrive.sim.scenario.Scenario` of a run of ``target`` (default: the
        design's single-run target), on the cached :meth:`conditions`."""
        return Scenario.build(self.design, target, label=label, conditions=self.conditions(duration_s, seed))

    def run(self, target=None, *, duration_s: float | None = None, seed: int | None = None, label: str = "",
            scenario: Scenario | None = None) -> SimResult:
        """Simulate one target (default: the design's single-run target).

        Parameters
        ----------
        target
            A target (:mod:`seadrive.world.targets`); ``None``: the design's single-run target.
        duration_s
            Length (s); default ``[simulation] duration_s``.
        seed
            Seed of the sensors (and, given explicitly, of an irregular sea).
        label
            Text naming the target in the result.
        scenario
            Run this scenario instead (``target``, ``duration_s`` and ``seed`` are then ignored).

        Returns
        -------
        SimResult
            Time series, pointing errors (arcsec) and torques of the run.
        """
        import time

        t_start = time.perf_counter()
        sc = scenario if scenario is not None else self.scenario(target, duration_s, seed, label)
        t_inputs = time.perf_counter() - t_start
        ref = sc.ref
        x0 = self.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))
        t1 = time.perf_counter()
        cam = self._camera_inputs(sc) if self.tracker is not None else None
        ro, track = self._closed_loop(sc, x0, cam)
        t_loop = time.perf_counter() - t1
        return self._result(sc, ro, track, None if cam is None else cam[2], {"inputs_s": t_inputs, "loop_s": t_loop})

    # ----------------------------------------------------------------------------------
    # the steps of a run
    def _camera_inputs(self, sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The tracked loop's exogenous rows, filled in place: ``(Y, u_true, cam_ex, est)``, the
        whole matrix and its views: the target's true direction at the samples the camera exposes
        (zero elsewhere), the camera's noise and dropouts, the estimator's inputs."""
        from .tracking import estimator_inputs, exo_views, exogenous_matrix

        cam = self.tracker.camera
        n = sc.conditions.n
        Y = exogenous_matrix(sc.y_ext)
        u_true, cam_ex, est = exo_views(Y, sc.y_ext.shape[1])
        u_true[:] = 0.0
        exp_idx = cam.exposed(n)  # the camera reads only these samples
        u_true[exp_idx] = sc.true_direction(exp_idx)[exp_idx]
        cam.exogenous(n, cam_ex)
        estimator_inputs(sc, self.tracker, cam_ex, est)
        return Y, u_true, cam_ex, est

    def _closed_loop(self, sc: Scenario, x0: np.ndarray, cam) -> tuple:
        """The closed loop from ``x0``: the compiled (or VM) loop of a symbolic controller, with the
        camera inside it when ``cam`` (:meth:`_camera_inputs`) is given, or the Python-stepped
        loop of any other controller (the camera then a :class:`~seadrive.sim.tracking.PythonTracker`).
        Returns the rollout and the tracker's per-sample outputs (``None`` without a camera)."""
        c = sc.conditions
        if self.symbolic:
            self.controller.reset()
            c0 = np.asarray(self.controller.x0(), float)
            if cam is None:
                return rollout(self.spec, x0, c0, c.w, sc.y_ext, fn=self._fn, lib=self._lib,
                               backend="c" if self._lib is not None else "vm"), None
            from .tracking import tracked_rollout

            Y, u_true, cam_ex, est = cam
            return tracked_rollout(self.spec, self.tracker, x0, c0, c.w, sc.y_ext, u_true, cam_ex, est, Y=Y,
                                   fn=self._fn, lib=self._lib)
        prep = getattr(self.controller, "prepare", None)
        if prep is not None:
            prep(sc.ref)
        outer = None
        y_ext = sc.y_ext
        if cam is not None:
            from .tracking import PythonTracker

            y_ext = sc.y_ext.copy()
            outer = PythonTracker(self.tracker, y_ext, cam[1], cam[2], cam[3])
        ro = rollout_python(self.spec, self.controller, x0, c.w, y_ext, lib=self._lib, outer=outer)
        return ro, None if outer is None else outer.out

    def _result(self, sc: Scenario, ro, track, cam_ex, timing: dict) -> SimResult:
        """The run's :class:`SimResult`: the pointing errors (the drive's ``los`` against the
        reference plus the camera loop's correction, when there is one), the series and the info."""
        from .metrics import pointing_errors

        c, ref = sc.conditions, sc.ref
        ia, ie = self.plant.index("az"), self.plant.index("el")
        az, el = ro.x[:, ia], ro.x[:, ie]
        ref_az, ref_el = np.asarray(ref.az, float), np.asarray(ref.el, float)
        correction = None
        if track is not None:  # the drive follows the corrected reference: its los is against that
            correction = track[:, :2].T.copy()
            ref_az, ref_el = ref_az + correction[0], ref_el + correction[1]
        errs = pointing_errors(
            ro.t, ref_az, ref_el, az, el, self.design.simulation.settle_s,
            target_az=sc.target_az, target_el=sc.target_el, euler=c.euler, mount=self.design.mount,
            keep=sc.visible(),
        )
        return SimResult(
            controller=self.name,
            t=ro.t,
            target_az=np.broadcast_to(sc.target_az, ro.t.shape).astype(float),
            target_el=np.broadcast_to(sc.target_el, ro.t.shape).astype(float),
            euler=c.euler,
            euler_meas=sc.euler_meas,
            ref_az=np.asarray(ref.az, float),
            ref_el=np.asarray(ref.el, float),
            az=az,
            el=el,
            torque=ro.u.T.copy(),
            torque_cmd=ro.u_cmd.T.copy(),
            torque_limit=self.torque_limit,
            errors=errs,
            correction=correction,
            tracker=None if track is None else np.vstack([track[:, 2:].T, cam_ex[:, 3]]),
            info={
                "design": self.design.name,
                "target": sc.label,
                "backend": ro.backend,
                "substeps": self.substeps,
                "rk4_step_s": self.spec.dt / self.substeps,
                "variable_inertia": self.variable_inertia,
                **timing,
                **({"tracker": self.outer["design"]} if self.outer is not None else {}),
                **({"attitude": c.attitude.to_dict()} if c.attitude is not None else {}),
                **sc.visibility_info(),
            },
        )
