"""The jobs the report and compare may run: what each writes and when it applies (an explicit table).

A job is a function ``job(design, folder, *, quiet, **kwargs) -> dict`` of one of the command
modules beside this one; :data:`JOBS` lists them under their keys (``"simulate:grid"`` is the
``simulate`` command with ``grid=True``). The report's sections name the job keys whose
outputs they show (:mod:`seadrive.report.sections`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..config.errors import DesignError
from ..config.schema import Design
from ..report.context import REPORT_FILE, SECTIONS
from .controllers import CONTROLLERS_FILES, job_controllers
from .design import DESIGN_FILES, job_design
from .disturbances import DISTURBANCE_FILES, job_disturbances
from .models import MODELS_FILES, job_models
from .mpc_timing import MPC_TIMING_FILES, _mpc_applies, job_mpc_timing
from .reference import REFERENCE_GRID_FILES, job_reference
from .simulate import COMPARE_FILES, GRID_FILES, SINGLE_FILES, _job_compare_inertia, job_simulate
from .tune import job_tune, tune_files


@dataclass(frozen=True)
class JobSpec:
    """One job the report may run: ``func(design, folder, quiet=, **kwargs)``.

    Attributes
    ----------
    key
        ``command`` or ``command:variant``.
    command
        The ``seadrive`` command it is part of.
    func
        The job function.
    files
        What it may write (for the output claim).
    applies
        ``applies(design)``: why it does not apply to a design, ``None`` when it does.
    kwargs
        Keywords passed to ``func``.
    after
        Jobs that must have finished before this one starts when the report runs jobs side by
        side (it reads their files, or they make a cached controller it would otherwise
        synthesise again).
    pool
        True when the job runs its own worker processes (``[simulation] workers``): the report
        then runs it with no other job beside it.
    """

    key: str
    command: str
    func: Callable[..., dict[str, Any]]
    files: tuple[str, ...]
    applies: Callable[[Design], str | None] | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    after: tuple[str, ...] = ()
    pool: bool = False


def _needs(*sections: str) -> Callable[[Design], str | None]:
    def check(d: Design) -> str | None:
        missing = []
        for sec in sections:
            obj: Any = d
            for part in sec.split("."):
                obj = getattr(obj, part, None)
                if obj is None:
                    break
            if obj is None:
                missing.append(f"[{sec}]")
        return f"no {', '.join(missing)} in the design" if missing else None

    return check

def _reference_applies(d: Design) -> str | None:
    if d.drive is None:
        return "no [drive] in the design"
    if d.study is None and getattr(d, "target", None) is None:
        return "no [study] grid and no [target] in the design"
    return None

def _spec(key: str, func: Callable[..., dict[str, Any]], files: Sequence[str],
          applies: Callable[[Design], str | None] | None, *, after: Sequence[str] = (), pool: bool = False,
          **kwargs: Any) -> JobSpec:
    return JobSpec(key, key.split(":")[0], func, tuple(files), applies, kwargs, tuple(after), pool)


#: the cascade that ``simulate`` synthesises into the per-user controller cache (the others read it back)
_CASCADE = ("simulate",)


#: every job the report and compare may run, in no particular order (the sections give the order)
JOBS: dict[str, JobSpec] = {
    s.key: s
    for s in (
        _spec("disturbances", job_disturbances, DISTURBANCE_FILES, _needs("study")),
        _spec("reference", job_reference, REFERENCE_GRID_FILES, _reference_applies),
        _spec("models", job_models, MODELS_FILES, _needs("drive", "study")),
        _spec("design", job_design, DESIGN_FILES, _needs("drive", "controller.cascade")),
        # the limiting terms, always (a run per term, in worker processes)
        _spec("simulate", job_simulate, SINGLE_FILES, _needs("drive"), pool=True, limits=True),
        _spec("simulate:grid", job_simulate, GRID_FILES, _needs("drive", "study"), after=_CASCADE, pool=True,
              grid=True),
        _spec("simulate:compare_inertia", _job_compare_inertia, COMPARE_FILES,
              _needs("drive", "study", "controller.cascade"), after=_CASCADE, pool=True),
        _spec("simulate:compare", job_simulate, SINGLE_FILES, _needs("drive"), after=_CASCADE, limits=False),
        _spec("mpc_timing", job_mpc_timing, MPC_TIMING_FILES, _mpc_applies, after=_CASCADE, pool=True),
        # tuning is minutes of work: the report runs it when the design asks for it with a [tune] section
        _spec("tune", job_tune, tune_files("cascade"), _needs("drive", "tune", "controller.cascade"),
              after=_CASCADE, pool=True, controller="cascade"),
        _spec("tune:lqg", job_tune, tune_files("lqg"), _needs("drive", "tune"), after=_CASCADE, pool=True,
              controller="lqg"),
        # it reads tune.json and tune_lqg.json from the folder
        _spec("controllers", job_controllers, CONTROLLERS_FILES, _needs("drive", "study", "tune"),
              after=("tune", "tune:lqg"), pool=True),
    )
}


def available_jobs() -> dict[str, Callable[..., dict[str, Any]]]:
    """``{job key: job function}`` of every registered job."""
    return {k: j.func for k, j in JOBS.items()}


def planned_jobs(design: Design, keys: Sequence[str] | None = None) -> tuple[list[str], list[str]]:
    """The job keys the report will run for ``design`` and notes on those it cannot."""
    avail = available_jobs()
    todo: list[str] = []
    notes: list[str] = []
    wanted = [k for s in SECTIONS for k in s.jobs] if keys is None else list(keys)
    titles = {k: s.title for s in SECTIONS for k in s.jobs}
    for k in dict.fromkeys(wanted):
        spec = JOBS[k]
        what = titles.get(k, k) + ("" if k == spec.command else f" ({k.split(':', 1)[1].replace('_', ' ')})")
        if k not in avail:
            notes.append(f"{what}: the `{spec.command}` command is not available in this version of seadrive.")
            continue
        why = spec.applies(design) if spec.applies else None
        if why:
            notes.append(f"{what}: {why}.")
            continue
        todo.append(k)
    return todo, notes


def parse_only(text: str | None, allowed: Sequence[str] | None = None) -> list[str] | None:
    """``--only`` value (comma-separated job keys) checked against :data:`JOBS`."""
    if text is None:
        return None
    keys = [k.strip() for k in text.split(",") if k.strip()]
    ok = list(allowed) if allowed is not None else list(JOBS)
    bad = [k for k in keys if k not in ok]
    if bad or not keys:
        raise DesignError(f"--only {text!r}: expected comma-separated job names from {', '.join(ok)}")
    return keys


def report_jobs() -> list[str]:
    """The job keys a full report runs, in order."""
    return list(dict.fromkeys(k for s in SECTIONS for k in s.jobs))


def report_files(design: Design, only: Sequence[str] | None = None) -> list[str]:
    """Every file ``seadrive report`` may write for ``design`` (what ``--force`` protects)."""
    names = [REPORT_FILE]
    for k in planned_jobs(design, only)[0]:
        names += list(JOBS[k].files)
    return list(dict.fromkeys(names))
