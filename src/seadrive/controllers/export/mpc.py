"""The export of the linear OSQP MPC: C99 with OSQP's own embedded solver, tables, ``.mat``.

:func:`export_files_mpc` is :func:`seadrive.controllers.export.export_files` for a
:class:`~seadrive.controllers.mpc.linear.LinearMPC`: the C (:mod:`.mpcgen`, :mod:`.mpcqp`),
the record of one closed-loop run, its replay through the C at export, ``controller.mat``
with the QP data per elevation bucket, ``schedule.csv``, ``controller.json`` and ``EXPORT.md``.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import cgen, mat
from .mpcgen import (
    MpcShape,
    _table_values,
    mpc_controller_c,
    mpc_controller_h,
    mpc_makefile,
    mpc_tables_c,
    mpc_tables_h,
)
from .mpcqp import osqp_sources, osqp_workspace, qp_tables
from .mpcreplay import mpc_replay_c, mpc_replay_csv, record_states

__all__ = ["mpc_replay_tolerance_nm", "export_files_mpc", "MPC_C_SOURCES", "schedule_keys"]

#: seadrive's own C files of an MPC export (OSQP's are listed in ``controller.json``).
MPC_C_SOURCES = ("controller.c", "mpc_tables.c", "qp_workspace.c")
#: include folders of an MPC export (relative to it).
MPC_INCLUDE_DIRS = (".", "osqp", "osqp/inc/public", "osqp/inc/private")


def mpc_replay_tolerance_nm(ctl) -> float:
    """The replay's tolerance (N m): OSQP's absolute termination tolerance on the scaled QP
    (``eps_abs``: the primal and dual residuals of a solve stopped by it) times the largest
    torque scale (a scaled move of 1 is ``torque_nm`` N m). Two runs of the same solver that
    differ in the last bits of their data may stop one iteration apart; their moves then differ
    by up to about this."""
    return float(ctl.qp.settings["eps_abs"]) * float(np.max(ctl.qp.su))


def schedule_keys(ctl, design) -> range:
    """The azimuth's elevation buckets the C tabulates: ``[elevation_min_deg, elevation_max_deg]``
    of ``[mount]`` (default 0 to 90 deg), one bucket of margin each side; outside them the C
    holds the nearest bucket."""
    mount = design.mount
    lo = 0.0 if mount.elevation_min_deg is None else mount.elevation_min_deg
    hi = 90.0 if mount.elevation_max_deg is None else mount.elevation_max_deg
    return range(ctl._key(math.radians(lo)) - 1, ctl._key(math.radians(hi)) + 2)


def _sources(ctl, design) -> tuple[dict[str, bytes], MpcShape, Any]:
    """The C files (name -> bytes) of ``ctl``, its shape and its tables."""
    fallback = ctl.fallback
    ks = None
    if fallback is not None:
        ks = cgen.kernel_source(fallback.symbolic(), prefix="sdc_")
    tables = qp_tables(ctl, schedule_keys(ctl, design))
    ctl.reset()  # OSQP's solver as a run starts: set up on the first bucket's matrices
    # the workspace holds the first bucket's data even when it is not tabulated (el0 = 0 below a
    # [mount] range): the first MPC sample's bucket, clamped into the table, then differs and is written
    wh, wc = osqp_workspace(ctl.qp.solver)
    sh = MpcShape(ctl, tables, ks)
    vals = _table_values(ctl, design, tables, None if fallback is None else fallback.x0())
    import casadi as ca
    import osqp

    versions = f"OSQP {osqp.__version__}" + (f", CasADi {ca.__version__}" if ks is not None else "")
    title = f"linear MPC (OSQP, N = {sh.N}, {1 / (sh.dt * sh.decim):g} Hz)"
    name = design.name
    files = {
        "controller.h": mpc_controller_h(sh, design_name=name, title=title).encode(),
        "controller.c": mpc_controller_c(sh, design_name=name, versions=versions).encode(),
        "mpc_tables.h": mpc_tables_h(vals).encode(),
        "mpc_tables.c": mpc_tables_c(vals, design_name=name).encode(),
        "qp_workspace.h": wh.encode(),
        "qp_workspace.c": wc.encode(),
        "Makefile": mpc_makefile().encode(),
        "replay.c": mpc_replay_c().encode(),
        **osqp_sources(),
    }
    return files, sh, tables


def export_files_mpc(ctl, design, t: NDArray[np.float64], Y: NDArray[np.float64], U: NDArray[np.float64], *,
                     run_note: str, check_c: bool = True) -> tuple[dict[str, bytes], dict[str, Any]]:
    """The contents of an MPC export folder (relative file name -> bytes) and what was verified.

    Parameters
    ----------
    ctl
        A :class:`~seadrive.controllers.mpc.linear.LinearMPC` (condensed form).
    design
        Its design.
    t, Y, U
        One closed-loop run of the simulator with ``ctl``: sample times (s), the controller's
        inputs ``(n, 11)`` and its torque commands ``(n, 2)`` (N m).
    run_note
        One line saying which run, for the replay header.
    check_c
        Build with the Makefile in a private temporary folder and run the replay.

    Raises
    ------
    ValueError
        ``ctl`` is not an exportable MPC.
    RuntimeError
        The C does not build or does not replay the run within the tolerance.
    """
    import osqp

    files, sh, tables = _sources(ctl, design)
    tol = mpc_replay_tolerance_nm(ctl)
    S = record_states(ctl, t, Y, U)  # the state after each sample; checks the record bit for bit
    files["replay.csv"] = mpc_replay_csv(
        t, Y, U, S, tolerance_nm=tol,
        header=[f"seadrive export of {design.name}: linear MPC, back-to-back record", run_note,
                "inputs: what the simulator's controller saw at each drive sample; torque_*_nm: the torque commands "
                "it returned (N m); z_*, f_prev_*: its state after the sample (observer, friction torque of the "
                "last MPC sample), reproduced bit for bit by stepping the controller over the record",
                "replay: the C's state is set to the record's before every MPC sample (open loop the MPC has a "
                "growing mode, about tenfold per second: a free run tests only bit-identity); ./replay --free runs "
                "it free",
                f"tolerance_nm: the solver's tolerance, OSQP eps_abs = {sh.eps_abs:g} on the scaled QP times the "
                f"torque scale {max(sh.su):g} N m (a scaled move of 1): solves of data that differ in the last bits "
                "(libm vs numpy's exp/tanh, summation order) may stop an iteration apart"],
    ).encode()
    verification: dict[str, Any] = {}
    if check_c:
        from . import check_c_replay

        check_c_replay(files, tol, verification, " (OSQP's sources: -std=c99 -O2)")
        m = re.search(r"max_abs_error_nm=(\S+) mean_step_ns=(\S+)", verification.get("c_replay", ""))
        if m:
            verification["c_replay_max_abs_error_nm"] = float(m.group(1))
            verification["c_mean_step_ns"] = float(m.group(2))
    osqp_files = sorted(n for n in files if n.startswith("osqp/"))
    extra = {"osqp_version": osqp.__version__, "verification": verification,
             "replay": {"samples": int(t.size), "run": run_note, "tolerance_nm": tol},
             "c_sources": [*MPC_C_SOURCES, *(n for n in osqp_files if n.endswith(".c"))],
             "c_include_dirs": list(MPC_INCLUDE_DIRS)}
    from .mpcdoc import mpc_document, mpc_markdown, mpc_mat, mpc_schedule_csv

    doc = mpc_document(ctl, design, sh, tables, extra)
    files["controller.mat"] = mat.mat_bytes(mpc_mat(ctl, design, sh, tables))
    files["schedule.csv"] = mpc_schedule_csv(ctl, tables).encode()
    files["EXPORT.md"] = mpc_markdown(ctl, design, sh, doc).encode()
    doc["files"] = sorted([*files, "controller.json"])
    import json

    from ...io.outputs import to_jsonable

    files["controller.json"] = (json.dumps(to_jsonable(doc), indent=1, allow_nan=False) + "\n").encode()
    return files, verification
