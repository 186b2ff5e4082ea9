"""What every command shares: the output claim (and the end of a ``--dry-run``) and loading a design."""

from __future__ import annotations

import argparse
import contextvars
from pathlib import Path

from ..config.errors import DesignError
from ..config.loader import load_design
from ..config.schema import Design
from ..io.lock import FolderBusy, folder_busy, lock_folder
from ..io.outputs import claim as _claim_outputs
from ..io.outputs import out_dir

_DRY_RUN: contextvars.ContextVar[bool] = contextvars.ContextVar("seadrive_dry_run", default=False)
#: ``--wait``: a folder another run holds is waited for, not refused
_WAIT: contextvars.ContextVar[bool] = contextvars.ContextVar("seadrive_wait", default=False)


class DryRunDone(Exception):
    """Raised by :func:`claim` under ``--dry-run``: the design loaded, the output folder is free."""


def claim(folder: Path, names: list[str], force: bool, *, last: bool = True) -> None:
    """Lock ``folder`` for this run (:mod:`seadrive.io.lock`; ``--wait``: until it is free),
    then :func:`seadrive.io.outputs.claim`; and the end of a ``--dry-run`` (unless not ``last``:
    a command claiming several folders).

    Every command claims its output files after loading and checking the design and before
    any work, so ``--dry-run`` stops here: everything a command checks up front has been checked.
    The lock is held until the command ends (:func:`seadrive.io.lock.release_all`).
    """
    if _DRY_RUN.get():
        busy = folder_busy(folder)
        if busy is not None:
            raise FolderBusy(busy)
    else:
        lock_folder(folder, wait=_WAIT.get(), force=force)
    _claim_outputs(folder, names, force)
    if last and _DRY_RUN.get():
        raise DryRunDone(str(folder))


def check_out_folder(folder: Path) -> None:
    """Refuse an output folder that cannot be one: a file in its place (or in the place of a
    folder above it), or a folder (or the nearest existing one above it) this user cannot write.

    Raises
    ------
    OutputRefused
        One line naming the path and what was expected.
    """
    import os

    p = Path(folder)
    probe = p
    while not probe.exists() and not probe.is_symlink() and probe != probe.parent:
        probe = probe.parent
    if not probe.exists():  # a dangling symbolic link, or nothing at all up to the root
        raise OutputRefused(f"--out {folder}: {probe} is a broken symbolic link: expected a folder")
    if not probe.is_dir():
        what = "the output folder" if probe == p else f"a folder above the output folder ({p})"
        raise OutputRefused(f"{probe}: a file, not a folder: expected {what} (--out another folder)")
    ro = False
    try:
        ro = bool(os.statvfs(probe).f_flag & getattr(os, "ST_RDONLY", 0))
    except OSError:
        pass
    if ro or not os.access(probe, os.W_OK | os.X_OK):
        why = "on a read-only file system" if ro else "not writable by you"
        raise OutputRefused(f"{probe}: {why}: expected a folder the results can be written to (--out another folder)")


class OutputRefused(DesignError):
    """The output folder cannot hold the results (a file in its place, not writable)."""


def begin(args: argparse.Namespace, name: str, files: list[str], plan: list[tuple[Design, str]], *,
          inputs: bool = True, last: bool = True) -> Path:
    """What every command does before any work: the checks of :func:`seadrive.jobs.preflight.preflight`
    (options, inputs, size), the output folder's (:func:`check_out_folder`), then the folder is
    created and claimed (:func:`claim`: the lock, ``files`` refused when present unless
    ``--force``); under ``--dry-run`` nothing is created and it stops at the claim.

    Parameters
    ----------
    args
        The command's options (``--out``, ``--force`` and those of ``preflight``).
    name
        The default folder's name (``results/<name>``).
    files
        What the command writes (refused when present, unless ``--force``).
    plan
        ``(design, job key)`` of each job the command runs.
    inputs
        Check each job's inputs here (``False``: the jobs refuse on their own, as in a report;
        a dry run checks them anyway).
    last
        As for :func:`claim` (``False``: the command claims more folders after this one).

    Returns
    -------
    Path
        The output folder, created (not under ``--dry-run``).
    """
    from .preflight import preflight

    preflight(args, plan, inputs=inputs or _DRY_RUN.get())
    folder = out_dir(args.out, name, create=False)
    check_out_folder(folder)
    if not _DRY_RUN.get():
        folder = out_dir(args.out, name)
    claim(folder, files, args.force, last=last)
    return folder


def _prepared(args: argparse.Namespace, files: list[str], *sections: str) -> tuple[Design, Path]:
    """Load the design, require ``sections``, run the checks and claim ``files`` in the output
    folder (:func:`begin`, before any work, so that a refused run costs nothing)."""
    design = load_design(args.design)
    for name in sections:
        design.require(name)
    folder = begin(args, design.name, files, [(design, args.command)])
    return design, folder


def _at(p: tuple[float, float]) -> str:
    return f"{p[0]:g},{p[1]:g}"


def grid_runs(design: Design, controller: str, points: list[tuple[float, float]],
              duration_s: float | None, *, axes: bool = False) -> dict:
    """Closed-loop runs of ``controller`` at the grid points ``(az, el)`` (deg): per point the LOS
    RMS and max (arcsec) and the torque peak (N m), with ``axes`` each axis' RMS too, and the wall
    time of the whole (s).

    Parameters
    ----------
    design
        The design.
    controller
        A registered controller name.
    points
        Grid points ``(az_deg, el_deg)``.
    duration_s
        Length of each run (s); ``None``: the simulator's default.
    axes
        Also give ``azimuth_rms_arcsec`` and ``elevation_rms_arcsec`` per run.
    """
    import time

    from ..sim.simulator import Simulator
    from ..world.targets import grid_point_target

    t0 = time.perf_counter()
    sim = Simulator(design, controller)
    rows = []
    for a, e in points:
        tg, lab = grid_point_target(design, a, e)
        r = sim.run(tg, duration_s=duration_s, label=lab)
        pe = r.to_dict()["pointing_error_arcsec"]
        row = {"az_deg": a, "el_deg": e, "los_rms_arcsec": pe["los"]["rms"], "los_max_arcsec": pe["los"]["max"]}
        if axes:
            row.update(azimuth_rms_arcsec=pe["azimuth"]["rms"], elevation_rms_arcsec=pe["elevation"]["rms"])
        row["torque_peak_nm"] = r.torque_peak()
        rows.append(row)
    return {"runs": rows, "wall_s": time.perf_counter() - t0}
