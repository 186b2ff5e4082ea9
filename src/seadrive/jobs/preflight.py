"""What a command checks before it computes: its inputs, and whether the job fits the machine.

Every command calls :func:`preflight` after loading the design and before it touches the
output folder, and ``--dry-run`` stops after it (:func:`seadrive.jobs.base.begin`), so a dry
run refuses exactly what the real run would refuse before computing:

- *Inputs* (:func:`check_inputs`): the irregular sea's spectrum and RAO table, the
  ``[target]`` (the TLE file read and checked field by field, one SGP4 evaluation at the
  epoch; a star's epoch), the drive clock (both axes at one ``sample_rate_hz``, the delay a
  whole number of periods), the controllers named (``--controller``, ``[controller]
  default``, ``[sweep] controllers``) and an MPC's rate (a whole divisor of the drive rate).
- *Size* (:func:`job_needs`, :func:`check_resources`): an estimate of the memory each job
  allocates (time series, grids, cases, worker processes) and of its run time, refused above
  the memory available on the machine (``MemAvailable`` of ``/proc/meminfo``, else
  ``os.sysconf``) or above ``--max-memory`` / ``--max-hours``, with one line that gives the
  estimate and the key to change.

The estimates are linear models whose coefficients were measured on ``tushev2015`` (peak
resident memory with ``/usr/bin/time -f %M`` at two run lengths, 2 shared cores; see each
constant). They are meant to be right within a factor of about two: enough to refuse a job
that is a thousand times too large before it allocates, not to budget a machine.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..config.errors import DesignError
from ..config.schema import Design, Range

__all__ = [
    "Need",
    "available_memory",
    "parse_size",
    "job_needs",
    "check_inputs",
    "check_resources",
    "preflight",
]

MIB = float(1 << 20)
GIB = float(1 << 30)

# ---- measured coefficients (peak RSS above the ~170 MB of an interpreter with numpy, CasADi,
# python-control and matplotlib imported) -------------------------------------------------
#: a worker process of its own (``--grid``, the sweep, the limiting-term study): imports, a
#: built closed loop (~180 MB measured for one ``seadrive`` process)
PROCESS_BYTES = 200 * MIB
#: closed loop per drive sample: ``seadrive simulate`` 223 MB at 10 s, 350 MB at 40 s at 2 kHz
#: (2.1 kB per sample: inputs, states, errors, the CSV and the figures), with a 25 % margin
SIM_BYTES_PER_SAMPLE = 2.6e3
#: study time series per sample: ``seadrive disturbances`` 186 MB at 60 001 samples, 241 MB at
#: 240 001 (305 B per sample), margin
STUDY_BYTES_PER_SAMPLE = 400.0
#: the study's ``(n_az, n_t)`` elevation-axis torque and its absolute value (2 x 8 B), margin
STUDY_BYTES_PER_AZ_SAMPLE = 32.0
#: the reference demand per sample: ``seadrive reference`` 223 MB at 60 001, 310 MB at 240 001
#: samples (480 B per sample), margin
REFERENCE_BYTES_PER_SAMPLE = 600.0
#: one grid point (result maps, the per-point documents, the figures' cells): 29 160 points
#: 10 s: 222 MB against 171 MB from the samples alone (1.7 kB per point), margin
BYTES_PER_POINT = 2.5e3
#: one sweep case held by the coordinating process (its record, ~1 kB of JSON as a dict)
BYTES_PER_CASE = 2.0e3
#: wall time of the closed loop per drive sample and controller (s): cascade 0.47 s for 60 s at
#: 2 kHz (benchmarks/simulate.py); the OSQP MPC ~62 us per 500 Hz step, the NMPC ~1.6 ms
SIM_SECONDS_PER_SAMPLE = {"cascade": 4e-6, "mpc": 4e-6 + 62e-6 / 4, "nmpc": 4e-6 + 1.6e-3 / 4}
#: study and reference per sample and grid point (disturbances 60 s x 160 points < 1 s)
STUDY_SECONDS_PER_POINT_SAMPLE = 1e-7
#: building a closed loop, a controller synthesis (cold caches: ~10-30 s)
BUILD_SECONDS = 20.0


@dataclass(frozen=True)
class Need:
    """What one job is estimated to take.

    Attributes
    ----------
    job
        The job (``simulate``, ``simulate --grid``, ``sweep`` ...).
    bytes
        Memory it allocates beyond this process' own (B), worker processes included.
    seconds
        Wall time (s).
    what
        How the estimate comes about (``120 001 samples: [simulation] duration_s = 60 s at
        [drive] sample_rate_hz = 2000 Hz``).
    key
        The design key (or option) that sets its size.
    """

    job: str
    bytes: float
    seconds: float
    what: str
    key: str


# --------------------------------------------------------------------------------------
# sizes
# --------------------------------------------------------------------------------------
def _count(r: Range) -> float:
    """Number of values of a grid range, without building it."""
    return math.floor((r.stop - r.start) / r.step + 1e-9) + 1.0


def _n(x: float) -> str:
    return f"{x:,.0f}".replace(",", " ") if x < 1e9 else f"{x:.3g}"


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _study_need(design: Design, job: str) -> Need:
    st = design.require("study")
    n_t = st.duration_s / st.dt_s + 1
    n_az, n_el = _count(st.az_deg), _count(st.el_deg)
    p = n_az * n_el
    per_sample = REFERENCE_BYTES_PER_SAMPLE if job == "reference" or st.axes == "reference" else STUDY_BYTES_PER_SAMPLE
    b_t = n_t * (per_sample + STUDY_BYTES_PER_AZ_SAMPLE * n_az)
    b_p = p * BYTES_PER_POINT
    secs = n_t * p * STUDY_SECONDS_PER_POINT_SAMPLE * (20.0 if job == "reference" else 1.0)
    if b_t >= b_p:
        what = f"{_n(n_t)} samples x {_n(n_az)} azimuths: [study] duration_s = {st.duration_s:g} s at dt_s = {st.dt_s:g} s"
        if STUDY_BYTES_PER_AZ_SAMPLE * n_az > per_sample:  # the azimuths' share of each sample dominates
            key = "[study] az_deg grid (a larger step), or duration_s"
        else:
            key = "[study] duration_s (or a larger dt_s)"
    else:
        what = f"{_n(p)} grid points: [study] az_deg x el_deg = {_n(n_az)} x {_n(n_el)}"
        key = "[study] az_deg / el_deg grid (a larger step)"
    return Need(job, b_t + b_p, secs, what, key)


def _target_need(design: Design) -> Need:
    tg = design.require("target")
    default = {"fixed": 60.0, "star": 600.0, "satellite": 600.0}[tg.kind]
    duration = tg.duration_s if tg.duration_s is not None else default
    if tg.duration_s is None and tg.find_pass:
        duration = 1800.0  # a pass of a low orbit lasts minutes; the search itself is a 1-day scan at 20 s
    n = duration / tg.dt_s + 1
    return Need("reference", n * REFERENCE_BYTES_PER_SAMPLE, n * 5e-6,
                f"{_n(n)} samples: [target] duration_s = {duration:g} s at dt_s = {tg.dt_s:g} s",
                "[target] duration_s (or a larger dt_s)")


def _controller_kind(name: str | None) -> str:
    return name if name in ("mpc", "nmpc") else "cascade"


def _sim_need(design: Design, job: str, duration: float, controller: str | None, *, runs: float = 1.0,
              processes: float = 0.0, key: str = "[simulation] duration_s", points_what: str = "") -> Need:
    dr = design.require("drive")
    fs = max(dr.azimuth.sample_rate_hz, dr.elevation.sample_rate_hz)
    n = duration * fs + 1
    delay = max(dr.azimuth.delay_s, dr.elevation.delay_s) * fs
    per_run = (n + delay) * SIM_BYTES_PER_SAMPLE
    mem = per_run * max(1.0, processes) + processes * PROCESS_BYTES
    secs = BUILD_SECONDS + runs * n * SIM_SECONDS_PER_SAMPLE[_controller_kind(controller)] / max(1.0, processes)
    what = (f"{_n(n)} samples per run: {key} = {duration:g} s at [drive] sample_rate_hz = {fs:g} Hz"
            + (f"; {points_what}" if points_what else ""))
    if delay > n:
        what += f"; a delay line of {_n(delay)} samples"
        key = "[drive] delay_s"
    elif processes > 1 and processes * PROCESS_BYTES > per_run:
        key = "--workers (or [simulation] workers)" if job != "sweep" else "--workers (or [sweep] workers)"
    return Need(job, mem, secs, what, key)


def _default_controller(design: Design, controller: str | None) -> str:
    if controller is not None:
        return controller
    ctl = design.controller
    return ctl.default if ctl is not None else "cascade"


def _tune_need(design: Design, job: str) -> Need:
    """Tuning (``tune``, ``tune:lqg``): scaled from the measured 70 s of ``seadrive tune`` on
    tushev2015 (3 starts of at most 300 evaluations) on an unloaded core. The controller comparison
    (``controllers``): up to five controllers, each run at the tuning's (at most two) worst points
    for the study's duration."""
    if job == "controllers":
        st = design.study
        return _sim_need(design, job, st.duration_s if st is not None else design.simulation.duration_s, "cascade",
                         runs=10.0, key="[study] duration_s")
    tu = design.tune
    starts, evals = (tu.starts, tu.max_evaluations) if tu is not None else (3, 300)
    return Need(job, 3e8, 70.0 * (starts / 3.0) * (evals / 300.0),
                f"{starts} starts of at most {evals} cost evaluations ([tune] starts, max_evaluations)",
                "[tune] starts and max_evaluations")


def job_needs(design: Design, job: str, *, controller: str | None = None, workers: int | None = None,
              n_cases: int | None = None) -> list[Need]:
    """The estimated needs of one job of ``design``.

    Parameters
    ----------
    design
        The design.
    job
        A job key of :data:`seadrive.jobs.registry.JOBS` (``disturbances``, ``reference``,
        ``simulate:grid`` ...), ``reference:target`` or ``sweep``.
    controller, workers, n_cases
        The command's ``--controller``, ``--workers`` and ``--cases``.
    """
    if job == "disturbances":
        return [_study_need(design, job)]
    if job == "reference":
        return [_study_need(design, job) if design.target is None else _target_need(design)]
    if job == "reference:grid":
        return [_study_need(design, "reference")]
    if job in ("models", "design"):
        st = design.study
        n_el = _count(st.el_deg) if st is not None else 1.0
        return [Need(job, n_el * 2e5, n_el * (0.5 if job == "design" else 0.05),
                     f"{_n(n_el)} design elevations of the [study] el_deg grid", "[study] el_deg grid (a larger step)")]
    sim = design.simulation
    name = _default_controller(design, controller)
    if job in ("simulate", "simulate:compare", "mpc_timing"):
        duration = min(sim.duration_s, 20.0) if job == "mpc_timing" else sim.duration_s
        limits = 0.0 if job != "simulate" else 11.0  # the limiting-term study: a run per term, in processes
        procs = 0.0 if not limits else float(min(workers or sim.workers or _cpus(), 11))
        return [_sim_need(design, job, duration, name, runs=1.0 + limits, processes=procs)]
    if job == "simulate:compare_inertia":
        return [_sim_need(design, job, sim.duration_s, "mpc", runs=20.0)]
    if job == "simulate:grid":
        st = design.require("study")
        p = _count(st.az_deg) * _count(st.el_deg)
        w = float(max(1, min(workers or sim.workers or _cpus(), p)))
        return [_sim_need(design, "simulate --grid", sim.duration_s, name, runs=p + 11, processes=w,
                          points_what=f"{_n(p)} grid points on {w:g} processes (--workers)")]
    if job == "sweep":
        return [_sweep_need(design, workers, n_cases)]
    if job in ("tune", "tune:lqg", "controllers"):
        return [_tune_need(design, job)]
    raise ValueError(f"job_needs: unknown job {job!r}")  # a programming error


def sweep_size(design: Design, n_cases: int | None = None) -> float:
    """Number of cases of the ``[sweep]`` (``--cases`` or seeds x every combination), without listing them."""
    sw = design.sweep
    if n_cases is not None:
        return float(n_cases)
    seeds = sw.seeds if sw is not None else 4
    if sw is None:
        return float(seeds)
    combos = 1
    for v in (sw.controllers, sw.sea_states, sw.headings_deg, sw.targets_deg):
        combos *= max(1, len(v))
    return float(combos) * seeds


def _sweep_need(design: Design, workers: int | None, n_cases: int | None) -> Need:
    from ..analysis.sweep import _sweep

    sw = _sweep(design)
    n = sweep_size(design, n_cases)
    asked = workers if workers is not None else sw.workers
    w = float(max(1, min(asked or _cpus(), n)))
    key = "--cases or [sweep] seeds" if n_cases is None else "--cases"
    held = n * BYTES_PER_CASE
    if sw.job == "closed_loop":
        one = _sim_need(design, "sweep", sw.duration_s, sw.controllers[0] if sw.controllers else
                        _default_controller(design, None), runs=n, processes=w, key="[sweep] duration_s")
        secs, per = one.seconds, one.bytes
    else:
        n_t = sw.duration_s / sw.dt_s + 1
        per = w * (PROCESS_BYTES + n_t * STUDY_BYTES_PER_SAMPLE)
        secs = n * (0.05 + n_t * 2e-7) / w
    mem = held + per
    what = f"{_n(n)} cases ({key}) on {w:g} processes"
    if held < per:
        key = "[sweep] duration_s (or --workers)"
    return Need("sweep", mem, secs, what, key)


# --------------------------------------------------------------------------------------
# limits
# --------------------------------------------------------------------------------------
def available_memory() -> float:
    """Memory available to a new allocation on this machine (B): ``MemAvailable`` of
    ``/proc/meminfo``, else ``os.sysconf`` free pages; ``inf`` when neither is known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES")) * float(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return math.inf


_SIZE = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*([kKmMgGtT]?)(?:i?[bB])?\s*$")


def parse_size(text: str) -> float:
    """``--max-memory``: bytes from ``8G``, ``500M``, ``1.5GiB``, ``2e9`` (binary multiples).

    Raises
    ------
    DesignError
        Not a positive size.
    """
    m = _SIZE.match(text)
    try:
        x = float(m.group(1)) * 1024.0 ** " kmgt".index(m.group(2).lower() or " ") if m else float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise DesignError(f"--max-memory {text!r}: expected a size such as 8G, 500M or 2e9 (bytes)")
    return x


def _size(b: float) -> str:
    if not math.isfinite(b) or b > 1e30:
        return "an unbounded amount"
    for unit, k in (("EiB", 1 << 60), ("PiB", 1 << 50), ("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20)):
        if b >= k:
            return f"{b / k:.3g} {unit}"
    return f"{b / 1024:.3g} KiB"


def _hours(s: float) -> str:
    if not math.isfinite(s) or s > 1e12:
        return "unbounded time"
    return f"{s / 3600:.3g} h" if s >= 3600 else f"{s / 60:.3g} min" if s >= 60 else f"{s:.2g} s"


def check_resources(source: str, needs: Sequence[Need], *, max_memory: str | None = None,
                    max_hours: float | None = None) -> None:
    """Refuse when a job's memory exceeds the machine's (or ``--max-memory``), or the jobs' time ``--max-hours``.

    Jobs run one after another: the memory needed is the largest job's, the time their sum.

    Raises
    ------
    DesignError
        One line: the estimate, how it comes about, and the key to change.
    """
    if not needs:
        return
    limit = parse_size(max_memory) if max_memory is not None else available_memory()
    big = max(needs, key=lambda n: n.bytes if math.isfinite(n.bytes) else math.inf)
    if not big.bytes <= limit:
        where = f"--max-memory {max_memory}" if max_memory is not None else "the memory available on this machine"
        raise DesignError(
            f"{source}: {big.job} needs {'' if _size(big.bytes).startswith('an') else 'about '}{_size(big.bytes)} "
            f"of memory ({big.what}), more than {where} "
            f"({_size(limit)}): expected a smaller {big.key}"
            + ("" if max_memory is not None else ", or --max-memory to set the limit")
        )
    if max_hours is not None:
        if not (math.isfinite(max_hours) and max_hours > 0):
            raise DesignError(f"--max-hours {max_hours:g}: expected a number of hours > 0")
        total = sum(n.seconds for n in needs)
        if not total <= max_hours * 3600.0:
            slow = max(needs, key=lambda n: n.seconds if math.isfinite(n.seconds) else math.inf)
            raise DesignError(
                f"{source}: {slow.job} takes {'' if _hours(slow.seconds).startswith('unb') else 'about '}"
                f"{_hours(slow.seconds)} ({slow.what}; all jobs {_hours(total)}), "
                f"more than --max-hours {max_hours:g}: expected a smaller {slow.key}, or a larger --max-hours"
            )


# --------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------
def _check_sea(design: Design) -> None:
    sea = design.sea
    if sea is None or sea.kind == "harmonic":
        return
    from ..world.sea import design_rao_table, spectrum_from_sea

    try:
        spectrum_from_sea(sea)
    except DesignError as exc:
        msg = str(exc)
        raise DesignError(msg if msg.startswith(design.source) else f"{design.source}: [sea] {msg}") from None
    design_rao_table(design)


def _check_target(design: Design) -> None:
    tg = design.target
    if tg is None or tg.kind != "satellite":
        return
    from pathlib import Path

    from ..world.targets import SatelliteTarget, read_tle

    base = Path(design.source).parent if design.source not in ("", "<string>") else Path(".")
    path = Path(tg.tle_file)
    path = path if path.is_absolute() else base / path
    try:
        name, l1, l2 = read_tle(path, tg.satellite)
    except DesignError as exc:
        raise DesignError(f"{design.source}: [target] tle_file = {tg.tle_file!r}: {exc}") from None
    SatelliteTarget(l1, l2, tg.utc, tg.dut1_s, tg.name or name, source=design.source).teme([0.0])


def check_controllers(design: Design, names: Iterable[tuple[str, str]]) -> None:
    """Each ``(controller name, where it was named)`` known, and an MPC's rate a divisor of the drive rate."""
    from ..controllers.registry import available_controllers

    known = available_controllers()
    for name, where in names:
        factory = name.split(":", 1)[0] + ":" if ":" in name else name  # "exported:DIR": the factory "exported:"
        if factory not in known:
            raise DesignError(f"{design.source}: {where} = {name!r}: expected a controller name, one of {', '.join(known)}")
        if name in ("mpc", "nmpc"):
            from ..controllers.mpc.model import mpc_decimation

            mpc_decimation(design)


def _controllers_of(design: Design, job: str, controller: str | None) -> list[tuple[str, str]]:
    ctl = design.controller
    default = (ctl.default if ctl is not None else "cascade", "[controller] default")
    if job in ("simulate", "simulate:grid", "simulate:compare"):
        return [(controller, "--controller") if controller is not None else default]
    if job == "simulate:compare_inertia":
        return [("cascade_constant", "the inertia comparison"), ("cascade_scheduled", "the inertia comparison"),
                ("mpc", "the inertia comparison")]
    if job == "mpc_timing":
        return [("nmpc" if default[0] == "nmpc" else "mpc", "the MPC timing")]
    if job == "sweep" and design.sweep is not None and design.sweep.job == "closed_loop":
        return [(c, "[sweep] controllers") for c in design.sweep.controllers] or [default]
    return []


def _check_sweep_seeds(design: Design, n_cases: int | None) -> None:
    """The cases' seeds (``[sea] seed`` + round) stay 64-bit integers."""
    sea = design.sea
    if sea is None or sea.kind == "harmonic":
        return
    combos = max(1.0, sweep_size(design, None) / (design.sweep.seeds if design.sweep is not None else 4))
    last = sea.seed + math.ceil(sweep_size(design, n_cases) / combos) - 1
    if last > 2**63 - 1:
        raise DesignError(f"{design.source}: [sea] seed = {sea.seed}: the sweep's last case would use seed {last}: "
                          "expected seeds within 64 bits (a smaller [sea] seed or fewer [sweep] seeds)")


def check_inputs(design: Design, job: str, *, controller: str | None = None, n_cases: int | None = None) -> None:
    """Every check ``job`` makes of its inputs before computing (see the module's docstring).

    Raises
    ------
    DesignError
        The first input the job would refuse.
    """
    _check_sea(design)
    if job == "reference" or (job in ("simulate", "simulate:compare", "mpc_timing")):
        _check_target(design)
    if job == "sweep":
        _check_sweep_seeds(design, n_cases)
    names = _controllers_of(design, job, controller)
    if names or job.startswith("simulate") or job == "mpc_timing":
        from ..plant.sensors import SensorSpec

        SensorSpec.from_design(design)  # one drive clock, a delay of whole periods
    check_controllers(design, names)


def _args_check(args: argparse.Namespace) -> None:
    for opt in ("workers", "cases"):
        v = getattr(args, opt, None)
        low = 1 if opt == "cases" else 0
        if v is not None and v < low:
            raise DesignError(f"--{opt} {v}: expected a whole number >= {low}")
    if getattr(args, "max_memory", None) is not None:
        parse_size(args.max_memory)
    mh = getattr(args, "max_hours", None)
    if mh is not None and not (math.isfinite(mh) and mh > 0):
        raise DesignError(f"--max-hours {mh:g}: expected a number of hours > 0")


def preflight(args: argparse.Namespace, plan: Sequence[tuple[Design, str]], *, inputs: bool = True) -> None:
    """The checks of a command before any work: its options, each job's inputs (unless ``inputs`` is
    false: the report lets each job refuse on its own) and the jobs' size together.

    Parameters
    ----------
    args
        The command's options (``--controller``, ``--workers``, ``--cases``, ``--max-memory``,
        ``--max-hours``).
    plan
        ``(design, job key)`` of every job the command will run.
    """
    _args_check(args)
    controller = getattr(args, "controller", None)
    workers = getattr(args, "workers", None)
    n_cases = getattr(args, "cases", None)
    needs: list[Need] = []
    for design, job in plan:
        if inputs:
            check_inputs(design, job, controller=controller, n_cases=n_cases)
        needs += job_needs(design, job, controller=controller, workers=workers, n_cases=n_cases)
    if plan:
        check_resources(plan[0][0].source, needs, max_memory=getattr(args, "max_memory", None),
                        max_hours=getattr(args, "max_hours", None))
