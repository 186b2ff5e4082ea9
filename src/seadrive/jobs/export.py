"""``seadrive export``: the synthesised controller out of the toolkit, proven equal to the design.

``seadrive export DESIGN [--controller NAME] [--out DIR] [--duration S]`` synthesises the
controller, runs the design's default closed loop once (``seadrive simulate``'s single run,
every drive sample) to record the controller's inputs and torques, writes the C, the
``.mat``, the tables and the record (:mod:`seadrive.controllers.export`), builds the C with
its own Makefile in a private temporary folder and replays the record through it. Everything
is built in a temporary sibling folder of ``DIR`` and renamed to ``DIR`` at the end: a folder
is either the whole export or absent. ``DIR`` (default ``results/<design>/export``) that
exists is refused unless ``--force``, and even then only when it is empty or an export.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Design, DesignError, load_design
from .base import _DRY_RUN, DryRunDone

__all__ = ["job_export", "cmd_export", "add_parsers", "EXPORT_HELP"]

EXPORT_HELP = (
    "export the synthesised controller for a drive: dependency-free C99 (controller.h/.c, Makefile), a "
    "back-to-back record of one closed-loop run (replay.csv + replay.c, proven at export), controller.mat "
    "(minimal state spaces per elevation, plant family), schedule.csv, controller.json, EXPORT.md"
)


def _resolve_name(design: Design, controller: str | None) -> str:
    if controller is None:
        ctl = getattr(design, "controller", None)
        controller = ctl.default if ctl is not None else "cascade"
    return controller


def _refuse(design: Design, name: str) -> None:
    """DesignError (one line) for a controller the export cannot take, before any work."""
    if name in ("cascade", "cascade_constant", "cascade_scheduled", "lqg"):
        return
    if name == "nmpc":
        mpc = getattr(getattr(design, "controller", None), "mpc", None)
        cg = getattr(mpc, "nmpc_codegen", None)
        how = "its NLP code generation is off ([controller.mpc] nmpc_codegen = false)" if cg is False else (
            "its NLP is solved by CasADi's solvers at every sample (no dependency-free C of the solver)")
        raise DesignError(f"{design.source}: controller 'nmpc' cannot be exported: {how}; export the cascade "
                          "with --controller cascade or the linear MPC with --controller mpc")
    if name == "mpc":  # --- the linear MPC (controllers/export/mpc.py) ---
        mpc = getattr(getattr(design, "controller", None), "mpc", None)
        if getattr(mpc, "qp_form", "condensed") != "condensed":
            raise DesignError(f"{design.source}: controller 'mpc' is exported in condensed form only: set "
                              "[controller.mpc] qp_form = \"condensed\"")
        return
    raise DesignError(f"{design.source}: controller {name!r} cannot be exported: expected cascade, "
                      "cascade_constant, cascade_scheduled, lqg or mpc")


def check_target(folder: Path, force: bool) -> None:
    """Refuse (``DesignError``) an existing ``folder`` unless ``force``; with ``force`` only an
    empty folder or a previous export (it has ``controller.json``) may be replaced."""
    if not folder.exists():
        return
    if not folder.is_dir():
        raise DesignError(f"{folder}: exists and is not a folder; pass --out another folder")
    entries = list(folder.iterdir())
    if not entries:
        return
    if not force:
        raise DesignError(f"{folder}: exists (a finished export); pass --force to overwrite or --out another folder")
    if not (folder / "controller.json").is_file():
        raise DesignError(f"{folder}: exists and is not an export folder (no controller.json): refusing to replace "
                          "it even with --force; pass --out another folder")


def _swap_in(tmp: Path, folder: Path) -> None:
    """Rename the finished ``tmp`` to ``folder``; a previous ``folder`` is moved aside first and
    removed after (the folder is never half written)."""
    old = None
    if folder.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=folder.parent))
        os.rmdir(old)
        os.rename(folder, old)
    try:
        os.rename(tmp, folder)
    except BaseException:
        if old is not None:
            os.rename(old, folder)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _record(design: Design, ctl, duration_s: float | None):
    """One closed-loop run of ``design`` with ``ctl`` (``duration_s`` long, default the design's):
    ``(result, Y, U, note)``, the controller's inputs and torques at every drive sample."""
    from ..controllers.export import replay
    from ..sim.simulator import Simulator
    from ..world.targets import _single_target

    run_design = design
    if duration_s is not None:  # a shorter record: the statistics' settling window shrinks with it
        sim_sec = design.simulation
        run_design = dataclasses.replace(design, simulation=dataclasses.replace(
            sim_sec, duration_s=float(duration_s), settle_s=min(sim_sec.settle_s, 0.5 * float(duration_s))))
    sim = Simulator(run_design, ctl)
    target, label = _single_target(run_design)
    sc = sim.scenario(target, label=label)
    res = sim.run(scenario=sc)
    Y = replay.controller_inputs(np.column_stack([res.az, res.el]), sim.spec.encoder_step, sim.spec.delay_samples,
                                 sc.y_ext)
    U = np.ascontiguousarray(res.torque_cmd.T)
    los = res.errors.stats["los"]
    note = (f"run: seadrive simulate {Path(design.source).name} (the single run: target {label}, "
            f"{res.t.size * sim.spec.dt:g} s at {1 / sim.spec.dt:g} Hz, seed {design.simulation.seed}, "
            f"{sim.substeps} RK4 sub-steps); los RMS {los.rms:.6g} arcsec, max {los.max:.6g} arcsec")
    return res, Y, U, note


def _write_folder(files: dict[str, bytes], folder: Path) -> None:
    """Write ``files`` (relative name -> bytes, nested folders allowed) into a temporary sibling
    of ``folder`` and rename it to ``folder`` (:func:`_swap_in`)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    try:
        mode = 0o777 & ~_umask()
        os.chmod(tmp, mode)
        for fname in sorted(files):
            path = tmp / fname
            if not path.parent.exists():
                path.parent.mkdir(parents=True)
                os.chmod(path.parent, mode)
            with open(path, "wb") as fh:
                fh.write(files[fname])
                fh.flush()
                os.fsync(fh.fileno())
        _swap_in(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def job_export(design: Design, folder: Path, *, controller: str | None = None, duration_s: float | None = None,
               force: bool = False, quiet: bool = False, check_c: bool = True) -> dict[str, Any]:
    """Export ``design``'s controller into ``folder`` (atomically, see the module docstring).

    Parameters
    ----------
    design
        The design.
    folder
        The export folder (created; its parent must be writable).
    controller
        ``cascade`` (default: ``[controller] default``), ``cascade_constant``,
        ``cascade_scheduled``, ``lqg``, ``mpc`` (the linear OSQP MPC); ``nmpc`` is refused with the reason.
    duration_s
        Length of the recorded run (s), default ``[simulation] duration_s``.
    force
        Replace an existing export.
    quiet
        Print nothing.
    check_c
        Build and replay the C at export (needs a C compiler; without one the export says so).

    Returns
    -------
    dict
        ``{"folder": Path, "files": [...], "verification": {...}, "controller": ...}``.

    Raises
    ------
    DesignError
        A controller that cannot be exported, a bad ``duration_s``, an existing folder, or an
        export that could not be proven (the C does not build or does not replay the record).
    """
    from ..controllers.export import export_files
    from ..sim.simulator import cached_controller

    name = _resolve_name(design, controller)
    _refuse(design, name)
    design.require("drive")
    if duration_s is not None and not duration_s > 0:
        raise DesignError(f"--duration {duration_s:g}: expected a positive number of seconds")
    folder = Path(folder)
    check_target(folder, force)
    t0 = time.perf_counter()
    ctl = cached_controller(design, name)
    res, Y, U, note = _record(design, ctl, duration_s)
    try:
        files, ver = export_files(ctl, res.t, Y, U, run_note=note, check_c=check_c, design=design)
    except ValueError as exc:
        raise DesignError(f"{design.source}: {exc}") from None
    except RuntimeError as exc:  # the C does not build or replay, a reduction is not exact: nothing is written
        raise DesignError(f"{design.source}: the export could not be proven, nothing written: {exc}") from None
    _write_folder(files, folder)
    wall = time.perf_counter() - t0
    if not quiet:
        los = res.errors.stats["los"]
        print(f"exported {ctl.name} of {design.name} to {folder} ({len(files)} files, {wall:.1f} s)")
        print(f"  record: {res.t.size} samples; los RMS {los.rms:.4g} arcsec, max {los.max:.4g} arcsec")
        for k, v in ver.items():
            print(f"  {k}: {v}")
    return {"folder": folder, "files": [folder / f for f in sorted(files)], "verification": ver, "controller": ctl,
            "result": res}


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def cmd_export(args: argparse.Namespace) -> int:
    """``seadrive export``: load, check, refuse early; then :func:`job_export`."""
    design = load_design(args.design)
    design.require("drive")
    name = _resolve_name(design, args.controller)
    _refuse(design, name)
    folder = Path(args.out) if args.out is not None else Path("results") / design.name / "export"
    check_target(folder, args.force)
    if args.dry_run or _DRY_RUN.get():
        raise DryRunDone(str(folder))
    job_export(design, folder, controller=name, duration_s=args.duration, force=args.force, quiet=args.quiet)
    return 0


def add_parsers(subparsers: argparse._SubParsersAction) -> None:
    """Add ``seadrive export`` to the CLI's sub-commands."""
    p = subparsers.add_parser("export", help=EXPORT_HELP, description=EXPORT_HELP)
    p.add_argument("design", metavar="DESIGN", help="design file (TOML), e.g. designs/tushev2015.toml")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="the export folder (default: results/<design name>/export/); built in a temporary sibling "
                        "folder and renamed at the end")
    p.add_argument("--force", action="store_true", help="replace an existing export folder")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.add_argument("--no-cache", action="store_true",
                   help="accepted as by every command; the export always computes anew (it verifies what it writes)")
    p.add_argument("--dry-run", action="store_true",
                   help="load and check the design and the output folder, then stop without computing")
    p.add_argument("--controller", metavar="NAME", default=None,
                   help="cascade, cascade_constant, cascade_scheduled, lqg or mpc (default: [controller] default); "
                        "nmpc is refused with the reason")
    p.add_argument("--duration", metavar="S", type=float, default=None,
                   help="length of the recorded closed-loop run in s (default: [simulation] duration_s)")
    p.set_defaults(func=cmd_export)
