"""The closed loop over the ``[study]`` grid, in processes, resumable."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config.errors import DesignError
from ..config.fields import folder_name_problem
from ..config.schema import Design
from ..io.lock import claimed_with_force
from ..sim.metrics import goal_verdict
from ..sim.simulator import Simulator, _code_digest
from ..units import GOAL_MAX_ARCSEC, GOAL_RMS_ARCSEC
from ..world.targets import grid_point_target
from .workers import die_with_parent

__all__ = [
    "GridResult",
    "run_grid",
]


# --------------------------------------------------------------------------------------
# the study grid, in parallel, resumable
# --------------------------------------------------------------------------------------
_WORKER: dict = {}


def _point_doc(sim: Simulator, az_deg: float, el_deg: float) -> dict:
    tgt, label = grid_point_target(sim.design, az_deg, el_deg)
    r = sim.run(tgt, label=label)
    doc = r.to_dict()
    doc["az_deg"], doc["el_deg"] = az_deg, el_deg
    doc["loop_s"] = r.info["loop_s"]
    stats = getattr(sim.controller, "stats", None)  # e.g. the MPC's solves, failures, fallback
    if hasattr(stats, "to_dict"):
        doc["controller_stats"] = stats.to_dict()
    return doc


def _in_fork(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child of this process; its result (or exception) comes back
    pickled through a pipe. The child starts from this process' objects as they are now and
    whatever it changes dies with it."""
    import pickle

    r, w = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child; coverage does not follow it)
        code = 0
        try:
            die_with_parent(parent)
            os.close(r)
            try:
                data = pickle.dumps((True, fn(*args, **kwargs)))
            except BaseException as exc:  # noqa: BLE001 (handed to the parent)
                try:
                    data = pickle.dumps((False, exc))
                except Exception:  # noqa: BLE001
                    data = pickle.dumps((False, RuntimeError(repr(exc))))
            with os.fdopen(w, "wb") as f:
                f.write(data)
        except BaseException:  # noqa: BLE001
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        data = f.read()
    _, status = os.waitpid(pid, 0)
    if not data:
        raise RuntimeError(f"grid point process {pid} died (wait status {status})")
    ok, val = pickle.loads(data)
    if not ok:
        raise val
    return val


def _grid_point(sim: Simulator, az_deg: float, el_deg: float) -> dict:
    """One grid point. A controller stepped from Python runs it in a fork of the process holding
    the never-run controller: every point starts from the same controller state whichever
    points its process ran before (``reset()`` of a controller need not restore everything,
    e.g. the adapted step size of a QP solver), so the grid equals single runs bit for bit."""
    if not sim.symbolic and hasattr(os, "fork"):
        return _in_fork(_point_doc, sim, az_deg, el_deg)
    return _point_doc(sim, az_deg, el_deg)


def _grid_worker(az_deg: float, el_deg: float) -> dict:
    sim = _WORKER.get("sim")
    if sim is None:  # spawned worker: build once per process
        sim = _WORKER["sim"] = Simulator(_WORKER["design"], _WORKER["controller"],
                                         variable_inertia=_WORKER["variable_inertia"])
    return _grid_point(sim, az_deg, el_deg)


def _grid_init(design: Design, controller, variable_inertia, parent: int) -> None:
    die_with_parent(parent)
    _WORKER.update(design=design, controller=controller, variable_inertia=variable_inertia)


def _point_file(a: float, e: float) -> str:
    """File name of a grid point: the full values (``repr`` of the floats: distinct points,
    distinct files, even 1e-5 deg apart)."""
    return f"az{float(a)!r}_el{float(e)!r}.json"


def _stored_point(p: Path, key: str, a: float, e: float) -> dict | None:
    """The stored point at ``p`` when it is this design's and code's, of exactly ``(a, e)``, and
    whole (the fields the grid's maps read); else ``None`` (it is computed again)."""
    import json

    try:
        doc = json.loads(p.read_text())
        ok = (isinstance(doc, dict) and doc.get("key") == key and doc.get("az_deg") == a and doc.get("el_deg") == e
              and all(isinstance(doc["pointing_error_arcsec"][k][s], float | int | None)
                      for k in ("los", "total_los", "azimuth", "elevation") for s in ("rms", "p95", "max"))
              and all(isinstance(doc[f][ax], float | int | None)
                      for f in ("torque_peak_nm", "saturated_fraction") for ax in ("azimuth", "elevation")))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return doc if ok else None


#: the modules a closed-loop result depends on: a stored grid point computed by other code
#: (an edited or updated seadrive) is not reused
_LOOP_PACKAGES = ("units.py", "geometry.py", "config", "world", "loads", "reference", "plant", "controllers", "sim")


def _design_key(design: Design, controller, variable_inertia) -> str:
    h = hashlib.sha256(repr((design, controller, variable_inertia)).encode())
    pkg = Path(__file__).resolve().parents[1]
    for m in _LOOP_PACKAGES:
        top = pkg / m
        for f in sorted(top.rglob("*.py")) if top.is_dir() else [top]:
            h.update(str(f.relative_to(pkg)).encode() + f.read_bytes())
    h.update(_code_digest([]).encode())  # the numerical libraries' versions
    return h.hexdigest()[:16]


def run_grid(design: Design, folder: Path, *, controller=None, variable_inertia: bool | None = None,
             workers: int | None = None, quiet: bool = False, keep: dict | None = None,
             force: bool | None = None) -> GridResult:
    """Every point of the ``[study]`` grid, in parallel processes, resumable.

    Each finished point is stored at once in ``simulate_grid_points/<controller>/`` (named by
    its full az/el values, with a key of the design, settings and code); a re-run skips the
    points already there, unless ``force`` (default: whether this process claimed ``folder``
    with ``--force``), which computes every point again. ``keep``: a dict that receives the
    (never-run) :class:`Simulator` under ``"sim"``. The worker processes die with this one.

    Returns
    -------
    GridResult
        The maps; ``.to_dict()`` is the ``simulate_grid.json`` document, ``.plot()`` the maps.
    """
    import time

    from ..io.console import progress

    st = design.require("study")
    az_list = list(st.az_deg.values())
    el_list = list(st.el_deg.values())
    sim0 = Simulator(design, controller, variable_inertia=variable_inertia)
    name = sim0.name
    key = _design_key(design, name, sim0.variable_inertia)
    if folder_name_problem(name) is not None:
        raise DesignError(f"controller name {name!r}: {folder_name_problem(name)}; expected one folder name")
    pdir = folder / "simulate_grid_points" / f"{name}_{'varJ' if sim0.variable_inertia else 'constJ'}"
    pdir.mkdir(parents=True, exist_ok=True)
    if force is None:
        force = claimed_with_force(folder)
    points = _PointStore(pdir, key)
    todo = points.load(az_list, el_list, force=force)
    _prepare_models(design, sim0, [e for _, e in todo])
    workers = max(1, min(workers or design.simulation.workers or os.cpu_count() or 1, len(todo)))  # no idle processes
    t0 = time.perf_counter()
    if not quiet and points.done:
        print(f"grid: {len(points.done)} of {len(az_list) * len(el_list)} points already done in {pdir}, resuming")
    with progress(total=len(todo), quiet=quiet, desc=f"grid {name}", unit="pt") as bar:
        points.bar = bar
        _compute_points(design, sim0, controller, todo, workers, points.store)
    if keep is not None:
        keep["sim"] = sim0
    return _grid_document(design, sim0, points.done, az_list, el_list, wall_s=time.perf_counter() - t0,
                          workers=workers)


#: elevation (deg) the deck's tilt adds or takes from a grid point's, for the models derived
#: before the points are forked (an elevation outside is derived in the point, as before)
_TILT_MARGIN_DEG = 15.0


def _prepare_models(design: Design, sim0: Simulator, els_deg: list[float]) -> None:
    """A controller that derives its models per elevation (the MPC: ``prepare_elevations``)
    derives those of every point's elevations (within the deck's tilt) once, here, before the
    points are forked: each point inherits them instead of deriving them again."""
    prep = getattr(sim0.controller, "prepare_elevations", None)
    if prep is None or not els_deg or sim0.symbolic:
        return
    import math

    ship = design.ship
    tilt = sum(abs(getattr(getattr(ship, a, None), "amplitude_deg", 0.0) or 0.0) for a in ("roll", "pitch"))
    margin = min(tilt + 1.0, _TILT_MARGIN_DEG) if tilt > 0 else _TILT_MARGIN_DEG
    prep(math.radians(min(els_deg) - margin), math.radians(max(els_deg) + margin))


class _PointStore:
    """The grid's finished points: one JSON file per point in ``pdir`` (:func:`_point_file`),
    valid under ``key`` (:func:`_stored_point`)."""

    def __init__(self, pdir: Path, key: str) -> None:
        self.pdir, self.key = pdir, key
        self.done: dict[tuple[float, float], dict] = {}
        self.bar = None

    def path(self, a: float, e: float) -> Path:
        return self.pdir / _point_file(a, e)

    def load(self, az_list: list[float], el_list: list[float], *, force: bool) -> list[tuple[float, float]]:
        """Read the points stored under this key (none with ``force``); returns the ``(az, el)``
        still to compute."""
        todo = []
        for e in el_list:
            for a in az_list:
                doc = None if force else _stored_point(self.path(a, e), self.key, a, e)
                if doc is not None:
                    self.done[(a, e)] = doc
                else:
                    todo.append((a, e))
        return todo

    def store(self, a: float, e: float, doc: dict) -> None:
        """Write one finished point (atomically) and count it on the progress bar."""
        from ..io.outputs import write_json

        doc["key"] = self.key
        write_json(self.path(a, e), doc)
        self.done[(a, e)] = doc
        if self.bar is not None:
            self.bar.update(1)


def _compute_points(design: Design, sim0: Simulator, controller, todo: list[tuple[float, float]], workers: int,
                    store) -> None:
    """Run the points ``todo``, in this process or in a pool of ``workers`` processes (forked
    from this one when possible: the simulator is inherited, not rebuilt; they die with this
    process), ``store(az, el, doc)`` each as it finishes."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if workers <= 1 or len(todo) <= 1:
        for a, e in todo:
            store(a, e, _grid_point(sim0, a, e))
        return
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")
    _WORKER.clear()
    if ctx.get_start_method() == "fork":
        _WORKER["sim"] = sim0  # inherited by the forked workers: no rebuild, no recompilation
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_grid_init,
                             initargs=(design, controller if isinstance(controller, str) else sim0.name,
                                       sim0.variable_inertia, os.getpid())) as ex:
        futs = {ex.submit(_grid_worker, a, e): (a, e) for a, e in todo}
        for fut in as_completed(futs):
            a, e = futs[fut]
            store(a, e, fut.result())
    _WORKER.clear()


def _grid_document(design: Design, sim0: Simulator, done: dict, az_list: list[float], el_list: list[float], *,
                   wall_s: float, workers: int) -> GridResult:
    """The :class:`GridResult` of the finished points ``done``."""

    def grid_of(f):
        return [[f(done[(a, e)]) for a in az_list] for e in el_list]

    return GridResult(
        controller=sim0.name,
        variable_inertia=sim0.variable_inertia,
        settle_s=design.simulation.settle_s,
        az_deg=az_list,
        el_deg=el_list,
        azimuth_of=design.require("study").azimuth_of,
        pointing_error_arcsec={
            k: {s: grid_of(lambda d, k=k, s=s: d["pointing_error_arcsec"][k][s]) for s in ("rms", "p95", "max")}
            for k in _KINDS
        },
        torque_peak_nm={ax: grid_of(lambda d, ax=ax: d["torque_peak_nm"][ax]) for ax in ("azimuth", "elevation")},
        saturated_fraction={ax: grid_of(lambda d, ax=ax: d["saturated_fraction"][ax]) for ax in ("azimuth", "elevation")},
        goal_met=grid_of(lambda d: goal_verdict(design.goal, d["pointing_error_arcsec"])["met"]),
        wall_s=wall_s,
        workers=workers,
        design_name=design.name,
    )


_KINDS = ("los", "total_los", "azimuth", "elevation")


@dataclass
class GridResult:
    """The closed loop at every point of the ``[study]`` grid; maps are lists ``[el][az]``.

    Attributes
    ----------
    controller, variable_inertia, settle_s
        The controller's name, the plant's J_az (variable or constant), the settling window (s).
    az_deg, el_deg, azimuth_of
        The grid (deg) and its azimuth convention.
    pointing_error_arcsec
        Per error kind (``los``, ``total_los``, ``azimuth``, ``elevation``) the ``rms``,
        ``p95`` and ``max`` maps (arcsec).
    torque_peak_nm, saturated_fraction
        Per axis the peak motor torque (N m) and the saturated share of the samples.
    goal_met
        Where the errors meet the ``[goal]`` section (:func:`seadrive.sim.metrics.goal_verdict`;
        by default ``los`` RMS <= 1 and max <= 5 arcsec).
    wall_s, workers
        Wall time of the points computed by this call (s) and the processes used.
    design_name
        The design's name (figure titles).
    """

    controller: str
    variable_inertia: bool
    settle_s: float
    az_deg: list[float]
    el_deg: list[float]
    azimuth_of: str
    pointing_error_arcsec: dict[str, dict[str, list[list[float]]]]
    torque_peak_nm: dict[str, list[list[float]]]
    saturated_fraction: dict[str, list[list[float]]]
    goal_met: list[list[bool]]
    wall_s: float
    workers: int
    design_name: str = ""

    def to_dict(self) -> dict:
        """The ``simulate_grid.json`` document (its keys are a contract)."""
        return {
            "controller": self.controller,
            "variable_inertia": self.variable_inertia,
            "settle_s": self.settle_s,
            "grid": {"az_deg": self.az_deg, "el_deg": self.el_deg, "azimuth_of": self.azimuth_of},
            "pointing_error_arcsec": self.pointing_error_arcsec,
            "torque_peak_nm": self.torque_peak_nm,
            "saturated_fraction": self.saturated_fraction,
            "goal_met": self.goal_met,
            "wall_s": self.wall_s,
            "workers": self.workers,
        }

    def worst_point(self, stat: str = "rms", kind: str = "los") -> tuple[float, float]:
        """``(az_deg, el_deg)`` of the grid point with the largest ``kind`` error ``stat``.

        Parameters
        ----------
        stat
            ``"rms"``, ``"p95"`` or ``"max"``.
        kind
            ``"los"``, ``"total_los"``, ``"azimuth"`` or ``"elevation"``.
        """
        m = np.array(self.pointing_error_arcsec[kind][stat])
        i, j = np.unravel_index(np.argmax(m), m.shape)
        return float(self.az_deg[j]), float(self.el_deg[i])

    def plot(self, stat: str = "rms"):  # noqa: ANN201 (matplotlib Figure)
        """The map of the ``los`` error ``stat`` (arcsec) over the grid, the goal as a red contour.

        Parameters
        ----------
        stat
            ``"rms"`` (contour at :data:`seadrive.units.GOAL_RMS_ARCSEC`) or ``"max"`` (at
            :data:`seadrive.units.GOAL_MAX_ARCSEC`).
        """
        from ..io import plots

        goals = {"rms": GOAL_RMS_ARCSEC, "max": GOAL_MAX_ARCSEC}
        if stat not in goals:
            raise ValueError(f"stat {stat!r}: expected 'rms' or 'max'")
        goal = goals[stat]
        az_label = ("EL-axis azimuth from bow (deg)" if self.azimuth_of == "elevation_axis"
                    else "LOS azimuth from bow (deg)")
        return plots.grid_map(
            self.az_deg, self.el_deg, np.array(self.pointing_error_arcsec["los"][stat]),
            title=f"{self.design_name}, {self.controller}: drive LOS error {stat.upper()} (arcsec), "
                  f"t >= {self.settle_s:g} s; red: goal {goal:g}",
            zlabel=f"los {stat} (arcsec)", az_label=az_label, el_label="elevation (deg)",
            contours=(goal,), fmt="{:.2g}",
        )
