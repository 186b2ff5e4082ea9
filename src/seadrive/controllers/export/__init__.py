"""Export of the synthesised controller: C99, ``.mat`` and tables, proven equal to the design.

:func:`export_files` turns a synthesised cascade (:class:`seadrive.controllers.cascade.runtime.CascadeController`)
and the record of one closed-loop run into the files of an export folder; :func:`verify`
builds the C in a private temporary folder with the strict flags and runs its replay against
the record. ``seadrive export`` (:mod:`seadrive.jobs.export`) runs the simulator for the record
and writes the folder atomically. ``exported:DIR`` (:mod:`.sil`) runs an export's C inside the
simulator (software in the loop).

Files
-----
``controller.h``, ``controller.c`` (:mod:`.cgen`: CasADi's C of the controller's one symbolic
update, wrapped in the documented struct API; for the linear MPC :mod:`.mpc`: the sample logic,
OSQP's embedded solver and the per-elevation tables), ``Makefile``, ``replay.c``, ``replay.csv``
(:mod:`.replay`), ``controller.mat`` (:mod:`.mat`), ``schedule.csv``, ``controller.json``,
``EXPORT.md`` (:mod:`.tables`).
"""

from __future__ import annotations

import re
import subprocess
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import cgen, mat, replay, tables

__all__ = ["FILES", "REPLAY_TOLERANCE_NM", "exportable", "export_files", "verify"]

#: The files of an export folder.
FILES = ("controller.h", "controller.c", "Makefile", "replay.c", "replay.csv", "controller.mat", "schedule.csv",
         "controller.json", "EXPORT.md")

#: Tolerance of the cascade's replay (N m): the C is CasADi's code of the same update the
#: simulator compiles, so it reproduces the simulator's torques to rounding (measured: exactly).
REPLAY_TOLERANCE_NM = 1e-9

_REPLAY_LINE = re.compile(r"samples=(\d+) max_abs_error_nm=(\S+) mean_step_ns=(\S+)")


def exportable(ctl) -> str | None:
    """``None`` when :func:`export_files` can export ``ctl``, else the reason it cannot (one line)."""
    from ..cascade.runtime import CascadeController
    from ..lqg.runtime import LqgController

    if isinstance(ctl, CascadeController | LqgController):
        return None
    name = getattr(ctl, "name", type(ctl).__name__)
    if name == "nmpc":
        return ("the nonlinear MPC solves an NLP with CasADi's solvers at every sample: no dependency-free C "
                "of it exists here (export the cascade with --controller cascade, or the linear MPC with "
                "--controller mpc)")
    if name == "mpc":  # --- linear MPC export (controllers/export/mpc.py) ---
        if getattr(ctl, "form", None) != "condensed":
            return "the linear MPC is exported in condensed form only ([controller.mpc] qp_form = \"condensed\")"
        return None
    return f"controller {name!r} cannot be exported: expected a cascade, the LQG or the linear MPC"


def export_files(ctl, t: NDArray[np.float64], Y: NDArray[np.float64], U: NDArray[np.float64], *,
                 run_note: str, check_c: bool = True, design=None) -> tuple[dict[str, bytes], dict[str, Any]]:
    """The contents of an export folder (file name -> bytes) and what was verified.

    Parameters
    ----------
    ctl
        A synthesised :class:`seadrive.controllers.cascade.runtime.CascadeController` or
        :class:`seadrive.controllers.lqg.runtime.LqgController` (its descriptions: :mod:`.lqg`).
    t, Y, U
        One closed-loop run of the simulator with ``ctl``: sample times (s), the controller's
        inputs ``(n, 11)`` and its torque commands ``(n, 2)`` (N m).
    run_note
        One line saying which run (design, target, duration, seed), for the replay header.
    design
        The design (needed for the linear MPC, which does not keep it).
    check_c
        Build the C with its Makefile in a private temporary folder and run the replay
        (:func:`verify`); its result goes into ``controller.json`` and ``EXPORT.md``. Without a
        C compiler the export is written with "not verified" and the reason.

    Raises
    ------
    ValueError
        ``ctl`` cannot be exported (:func:`exportable`).
    RuntimeError
        The record does not reproduce the run's torques through the CasADi update itself, a
        minimal realisation is not exact, or the C build or its replay fails: nothing would be
        proven, nothing is returned.
    """
    import casadi as ca

    why = exportable(ctl)
    if why is not None:
        raise ValueError(why)
    if getattr(ctl, "name", None) == "mpc":  # --- linear MPC export ---
        from .mpc import export_files_mpc

        if design is None:
            raise ValueError("the linear MPC's export needs its design (export_files(..., design=...))")
        return export_files_mpc(ctl, design, t, Y, U, run_note=run_note, check_c=check_c)
    fn = ctl.symbolic()
    err = replay.check_symbolic(fn, ctl.x0(), Y, U)
    if not err <= REPLAY_TOLERANCE_NM:
        raise RuntimeError(f"the recorded inputs do not reproduce the run's torques (max error {err:.3g} N m)")
    ks = cgen.kernel_source(fn)
    kind = None
    if ctl.name == "lqg":
        from . import lqg as kind
    meta = kind.c_meta(ctl) if kind is not None else _cascade_meta(ctl)
    files: dict[str, bytes] = {}
    files["controller.h"] = cgen.controller_h(ks, design_name=ctl.design.name, dt=ctl.dt,
                                              delay_samples=meta["delay_samples"], torque_max=ctl.torque_max,
                                              state_names=meta["state_names"], title=meta["title"]).encode()
    files["controller.c"] = cgen.controller_c(ks, design_name=ctl.design.name, source_note=meta["source_note"]).encode()
    files["Makefile"] = cgen.makefile().encode()
    files["replay.c"] = cgen.replay_c().encode()
    files["replay.csv"] = _record_csv(ctl, t, Y, U, run_note, err)
    verification: dict[str, Any] = {"casadi_update_replay_max_error_nm": err}
    if check_c:
        check_c_replay(files, REPLAY_TOLERANCE_NM, verification, "")
    extra = {"casadi_version": ca.__version__,
             "replay": {"samples": int(t.size), "run": run_note, "tolerance_nm": REPLAY_TOLERANCE_NM},
             "files": list(FILES)}
    if kind is not None:  # the LQG's own tables, state spaces and prose (seadrive.controllers.export.lqg)
        more, doc = kind.describe(ctl, verification, extra)
        files.update(more)
        files["controller.json"] = _json(doc)
        return files, verification
    table = tables.schedule_table(ctl)
    spaces = mat.controller_state_spaces(ctl)
    plants = mat.plant_family(ctl.design, spaces["azimuth"]["el"])
    files["controller.mat"] = mat.mat_bytes(mat.mat_document(ctl, spaces, plants, {"schedule": table}))
    files["schedule.csv"] = tables.schedule_csv(table).encode()
    extra = {"casadi_version": ca.__version__, "verification": verification, **extra}
    files["controller.json"] = _json(tables.controller_document(ctl, table, spaces, extra))
    files["EXPORT.md"] = tables.export_markdown(ctl, table, spaces, extra).encode()
    return files, verification


def _record_csv(ctl, t, Y, U, run_note: str, err: float) -> bytes:
    """The cascade's (and the LQG's) ``replay.csv``."""
    return replay.replay_csv(
        t, Y, U, tolerance_nm=REPLAY_TOLERANCE_NM,
        header=[f"seadrive export of {ctl.design.name}: {ctl.name} controller, back-to-back record",
                run_note,
                "inputs: what the simulator's controller saw at each drive sample (encoder readings quantised "
                "and delayed, gyro, reference); torque_*_nm: the torque commands it returned (N m)",
                "the exported C must reproduce them to tolerance_nm (rounding); at export the CasADi update "
                f"itself reproduced them to {err:.3g} N m"],
    ).encode()


def check_c_replay(files: dict[str, bytes], tolerance_nm: float, verification: dict[str, Any], build_note: str) -> None:
    """Build and replay (:func:`verify`), record the result in ``verification`` (``c_build``,
    ``c_replay``; without a compiler ``c_replay`` says "not verified" and why).

    Parameters
    ----------
    files
        The export's files.
    tolerance_nm
        The replay's tolerance (N m), for the message.
    verification
        Updated in place.
    build_note
        Appended to the ``c_build`` line (e.g. the flags of third-party sources).

    Raises
    ------
    RuntimeError
        The build fails, or the replay exceeds its tolerance.
    """
    try:
        res = verify(files)
    except RuntimeError as exc:
        if "no C compiler" not in str(exc) and "no 'make'" not in str(exc):
            raise
        verification["c_replay"] = f"not verified: {exc}"
        return
    if not res["passed"]:
        raise RuntimeError(f"the exported C does not reproduce the run: {res['line']} "
                           f"(tolerance {tolerance_nm:g} N m)")
    verification["c_build"] = f"make with {' '.join(cgen.STRICT_CFLAGS)}{build_note}: ok"
    verification["c_replay"] = res["line"]


def _cascade_meta(ctl) -> dict[str, Any]:
    """What :mod:`.cgen` needs beside the cascade's update (as :func:`.lqg.c_meta` for the LQG)."""
    return {"state_names": tables.state_names(ctl), "title": f"{ctl.name} controller ({ctl.cascade.schedule} gains)",
            "delay_samples": tuple(ctl.m),
            "source_note": "seadrive.controllers.cascade.runtime.CascadeController.symbolic() (the synthesised cascade "
                           "of both axes),"}


def _json(doc: dict[str, Any]) -> bytes:
    import json

    from ...io.outputs import to_jsonable

    return (json.dumps(to_jsonable(doc), indent=1, allow_nan=False) + "\n").encode()


def verify(files: dict[str, bytes], *, timeout_s: float = 600.0) -> dict[str, Any]:
    """Build the export with ``make`` (its own Makefile and flags) in a private temporary folder and
    run ``./replay replay.csv``.

    Returns
    -------
    dict
        ``{"samples": N, "max_abs_error_nm": X, "mean_step_ns": Y, "passed": bool, "line": the
        replay's output}``.

    Raises
    ------
    RuntimeError
        No C compiler or ``make``, the build failed (the compiler's message), or the replay
        printed no result.
    """
    import os
    import shutil

    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise RuntimeError(f"no C compiler {cc!r} on PATH")
    if shutil.which("make") is None:
        raise RuntimeError("no 'make' on PATH")
    with cgen.private_dir() as folder:
        for n, data in files.items():  # the sources, Makefile and record (nested folders: an MPC's osqp/)
            if n.endswith((".mat", ".md", ".json")):
                continue
            path = os.path.join(folder, n)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "wb") as fh:
                fh.write(data)
        r = subprocess.run(["make", "-s", f"CC={cc}", "all"], cwd=folder, capture_output=True, text=True,
                           check=False, timeout=timeout_s)
        if r.returncode != 0:
            raise RuntimeError(f"make failed: {(r.stderr or r.stdout).strip()[:800]}")
        r = subprocess.run(["./replay", "replay.csv"], cwd=folder, capture_output=True, text=True, check=False,
                           timeout=timeout_s)
    m = _REPLAY_LINE.search(r.stdout)
    if m is None:
        raise RuntimeError(f"replay printed no result (exit {r.returncode}): {(r.stderr or r.stdout).strip()[:300]}")
    return {"samples": int(m.group(1)), "max_abs_error_nm": float(m.group(2)), "mean_step_ns": float(m.group(3)),
            "passed": r.returncode == 0, "line": m.group(0)}
