"""The MPC export's back-to-back record and its replay.

Run open loop on recorded inputs, the linear MPC (observer and feedback together) has a growing
mode: the simulator's own controller, stepped over its own record with the first reference
angle moved by one ulp, leaves the record's torques by 2e-4 N m after 2 s, 2.5 N m after 6 s
and 260 N m after 8 s (tenfold per second; measured on tushev2015). A free-running replay of a
60 s record therefore tests nothing but bit-identity (numpy's SIMD ``tanh``/``exp`` and BLAS
summation orders differ from libm's and C's in the last bit). The record holds, besides the
inputs and the torques, the controller's state after every sample (observer ``z`` and the
friction torque of the last MPC sample); ``replay.c`` sets the C's state to the record's
before every MPC sample (``seadrive_ctl_anchor``) and compares every torque: each sample's
computation -- window, observer update, friction model, QP data, OSQP's solve from the C's own
warm start, plan, limits -- is checked from the record's state. ``./replay replay.csv --free``
runs it free for comparison.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..base import Measurement
from .cgen import FIELDS, REPLAY_PARSE_ROW_C
from .replay import COLUMNS, csv_text, read_csv

__all__ = ["record_states", "mpc_replay_csv", "read_mpc_replay", "mpc_replay_c"]


def record_states(ctl, t: NDArray[np.float64], Y: NDArray[np.float64], U: NDArray[np.float64]) -> NDArray[np.float64]:
    """The controller's state after every sample of a record: ``(n, n_z + 2)`` rows of the
    observer state and the friction torque of the last MPC sample (N m), by stepping ``ctl``
    (reset) over the recorded inputs.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.mpc.linear.LinearMPC` that made the record.
    t, Y, U
        Sample times (s), inputs ``(n, 11)``, torques ``(n, 2)`` (N m) of the record.

    Raises
    ------
    RuntimeError
        The steps do not reproduce the recorded torques bit for bit (the record is not this
        controller's run).
    """
    ctl.reset()
    n = t.size
    na = 2
    out = np.zeros((n, ctl.qp.nt + na + na))
    for k in range(n):
        y = Y[k]
        m = Measurement(t=float(t[k]), angle=y[0:2].copy(), gyro=y[2:5].copy(), ref_angle=y[5:7].copy(),
                        ref_rate=y[7:9].copy(), ref_accel=y[9:11].copy())
        u = ctl.step(m)
        if not (u[0] == U[k, 0] and u[1] == U[k, 1]):
            raise RuntimeError(f"the controller stepped over the record does not reproduce its torque at sample {k}")
        z = ctl.observer.z
        if z is not None:
            out[k, : z.size] = z
        if ctl._dk0 is not None:
            out[k, -na:] = ctl._dk0
    ctl.reset()
    return out


def mpc_replay_csv(t, Y, U, S, *, tolerance_nm: float, header: list[str]) -> str:
    """``replay.csv`` of an MPC export: the cascade's columns, then the state after each sample
    (``z_0..``, ``f_prev_az_nm``, ``f_prev_el_nm``); numbers as ``%.17g``.

    Parameters
    ----------
    t, Y, U, S
        Sample times (s), inputs ``(n, 11)``, torques ``(n, 2)`` (N m), states (:func:`record_states`).
    tolerance_nm
        The replay's tolerance (N m), written into the header.
    header
        Comment lines (without ``#``).
    """
    nz = S.shape[1] - 2
    cols = (*COLUMNS, *(f"z_{i}" for i in range(nz)), "f_prev_az_nm", "f_prev_el_nm")
    return csv_text(cols, np.column_stack([t, Y, U, S]), tolerance_nm=tolerance_nm, header=header)


def read_mpc_replay(path) -> tuple[float, NDArray, NDArray, NDArray, NDArray]:
    """``(tolerance_nm, t, Y, U, S)`` from an MPC export's ``replay.csv`` (``S``: the state
    columns).

    Parameters
    ----------
    path
        The file.

    Raises
    ------
    ValueError
        No ``tolerance_nm`` line, or not the MPC record's leading columns.
    """
    tol, names, data = read_csv(path)
    if tol is None or names is None or names[: len(COLUMNS)] != COLUMNS or names[-1] != "f_prev_el_nm":
        raise ValueError(f"{path}: expected a 'tolerance_nm =' line and the MPC record's columns")
    k = len(COLUMNS)
    return tol, data[:, 0], data[:, 1 : k - 2], data[:, k - 2 : k], data[:, k:]


_REPLAY_C = r"""/* replay.c: back-to-back test of the exported MPC against the simulator.
 *
 * ./replay replay.csv [--free]   steps the controller over every row of the file (the inputs the
 * simulator's controller saw in one closed-loop run) and compares its torques with the
 * simulator's. Before each MPC sample the controller's state is set to the record's state
 * after the previous sample (seadrive_ctl_anchor: observer, friction torque, held torque); with
 * --free it runs from seadrive_ctl_init alone (open loop the MPC has a growing mode: a
 * free run leaves the record after a few seconds whatever the last-bit differences).
 * Prints samples=N max_abs_error_nm=X mean_step_ns=Y; exit 0 when X is within the header's
 * tolerance_nm, 1 when not, 2 when the file cannot be read. mean_step_ns: the mean over all
 * samples of each step's wall clock (CLOCK_MONOTONIC around the call alone); a second line gives
 * the median and p99 of the steps at MPC samples (the ones that solve the QP).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>

#include "controller.h"

#define NIN @NIN@
#define NZ SEADRIVE_CTL_N_OBSERVER
#define NCOL (1 + NIN + 2 + NZ + 2)

@PARSE_ROW@

static double *read_rows(const char *path, size_t *n_out, double *tol)
{
    FILE *f = fopen(path, "r");
    char line[16384];
    double *rows = NULL;
    size_t n = 0, cap = 0;
    int header_seen = 0;
    if (f == NULL) {
        perror(path);
        return NULL;
    }
    while (fgets(line, (int)sizeof line, f) != NULL) {
        if (line[0] == '#') {
            const char *p = strstr(line, "tolerance_nm =");
            if (p != NULL) *tol = strtod(p + strlen("tolerance_nm ="), NULL);
            continue;
        }
        if (!header_seen) {
            header_seen = 1;
            continue;
        }
        if (n == cap) {
            double *grown;
            cap = cap ? 2 * cap : 4096;
            grown = (double *)realloc(rows, cap * NCOL * sizeof(double));
            if (grown == NULL) break;
            rows = grown;
        }
        if (!parse_row(line, rows + n * NCOL)) {
            fprintf(stderr, "%s: malformed row %lu (expected %d numbers)\n", path, (unsigned long)(n + 1), NCOL);
            free(rows);
            fclose(f);
            return NULL;
        }
        ++n;
    }
    fclose(f);
    *n_out = n;
    return rows;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    static seadrive_ctl_t ctl;
    seadrive_ctl_in_t in;
    seadrive_ctl_out_t out;
    struct timespec t0, t1;
    double tol = -1.0, max_err = 0.0, ns;
    double *rows, *torque, *step_ns, total_ns;
    size_t n = 0, k, n_mpc = 0;
    int free_run = argc == 3 && strcmp(argv[2], "--free") == 0;

    if (argc != 2 && !free_run) {
        fprintf(stderr, "usage: %s replay.csv [--free]\n", argv[0]);
        return 2;
    }
    rows = read_rows(argv[1], &n, &tol);
    if (rows == NULL || n == 0 || !(tol >= 0.0)) {
        fprintf(stderr, "%s: no rows, or no 'tolerance_nm =' in the header\n", argv[1]);
        free(rows);
        return 2;
    }
    torque = (double *)malloc(2 * n * sizeof(double));
    if (torque == NULL) {
        free(rows);
        return 2;
    }
    step_ns = (double *)malloc((n / SEADRIVE_CTL_DECIMATION + 1) * sizeof(double));
    if (step_ns == NULL) {
        free(rows);
        free(torque);
        return 2;
    }
    seadrive_ctl_init(&ctl);
    total_ns = 0.0;
    for (k = 0; k < n; ++k) {
        const double *r = rows + k * NCOL;
        double dt_ns;
        if (!free_run && k > 0 && k % SEADRIVE_CTL_DECIMATION == 0) {
            const double *p = rows + (k - 1) * NCOL;
            seadrive_ctl_anchor(&ctl, p + 1 + NIN + 2, p + 1 + NIN + 2 + NZ, p + 1 + NIN);
        }
@INPUTS@
        clock_gettime(CLOCK_MONOTONIC, &t0);
        seadrive_ctl_step(&ctl, &in, &out);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        dt_ns = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
        total_ns += dt_ns;
        if (k % SEADRIVE_CTL_DECIMATION == 0) step_ns[n_mpc++] = dt_ns;
        torque[2 * k] = out.torque_az_nm;
        torque[2 * k + 1] = out.torque_el_nm;
    }
    for (k = 0; k < n; ++k) {
        const double *r = rows + k * NCOL;
        double e0 = fabs(torque[2 * k] - r[1 + NIN]);
        double e1 = fabs(torque[2 * k + 1] - r[2 + NIN]);
        if (!(e0 <= max_err)) max_err = e0;  /* a NaN counts as an error */
        if (!(e1 <= max_err)) max_err = e1;
    }
    ns = total_ns / (double)n;
    qsort(step_ns, n_mpc, sizeof(double), cmp_double);
    printf("samples=%lu max_abs_error_nm=%.3g mean_step_ns=%.1f\n", (unsigned long)n, max_err, ns);
    printf("mpc_samples=%lu median_mpc_step_ns=%.1f p99_mpc_step_ns=%.1f\n", (unsigned long)n_mpc,
           step_ns[n_mpc / 2], step_ns[(size_t)(0.99 * (double)(n_mpc - 1))]);
    free(rows);
    free(torque);
    free(step_ns);
    return max_err <= tol ? 0 : 1;
}
"""


def mpc_replay_c() -> str:
    """``replay.c`` of an MPC export (anchored replay; see the module docstring)."""
    ins = "\n".join(f"        in.{cf} = r[{1 + i}];" for i, (_n, cf, _u, _d) in enumerate(FIELDS))
    return _REPLAY_C.replace("@PARSE_ROW@", REPLAY_PARSE_ROW_C).replace("@NIN@", str(len(FIELDS))).replace("@INPUTS@", ins)
