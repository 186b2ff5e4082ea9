"""C99 code of a symbolic controller: CasADi's generated update wrapped in a struct API.

The exported code *is* the design: the body of ``seadrive_ctl_step`` is the C that CasADi's
code generator writes for the controller's one symbolic update ``(x, y) -> (x_next, u)``
(:class:`seadrive.controllers.base.SymbolicController`), the same function the simulator
compiles into its closed loop and ``step`` evaluates. Nothing is re-implemented by hand.

What is done to CasADi's output (:func:`kernel_source`), so that it is dependency-free C99
clean under ``-std=c99 -pedantic -Wall -Wextra -Werror -Wconversion -Wshadow``:

* only the update itself (``casadi_f0``) and the internal helpers it calls (``casadi_fmax``
  ...) are kept, all made ``static`` and renamed with a private prefix; CasADi's public
  interface (names, sparsity patterns, reference counting, ``checkout``) is dropped: the
  caller sees only the documented ``seadrive_ctl_*`` API;
* ``casadi_real`` becomes ``double``, ``casadi_int`` becomes ``int``;
* the work arguments the update does not use get a ``(void)`` cast (``-Wunused-parameter``).

The work vectors CasADi asks for (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``) are fixed-size
arrays inside the caller-owned state struct: no heap, no globals (the only file-scope
objects are functions).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "CFLAGS",
    "STRICT_CFLAGS",
    "FIELDS",
    "KernelSource",
    "kernel_source",
    "controller_h",
    "controller_c",
    "makefile",
    "replay_c",
    "SIL_SHIM",
    "private_dir",
    "compile_private",
    "load_library",
]

#: Flags of the export's Makefile (the drive engineer's build).
CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")
#: The same, stricter: implicit conversions and shadowed names are errors too.
STRICT_CFLAGS = CFLAGS + ("-Wconversion", "-Wshadow")

#: The controller's inputs in the order of :data:`seadrive.controllers.base.Y_LAYOUT`:
#: ``(name in Y_LAYOUT, C field, unit, description)``.
FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("az", "az_rad", "rad", "azimuth encoder angle (load side, deck frame), as it reaches the controller: "
     "quantised and delayed by the measurement delay (the controller compensates the delay)"),
    ("el", "el_rad", "rad", "elevation encoder angle above the deck plane, same conventions"),
    ("p", "gyro_p_rad_s", "rad/s", "ship body rate about x (bow, roll), from the ship-rate gyro, delayed like the encoders"),
    ("q", "gyro_q_rad_s", "rad/s", "ship body rate about y (starboard, pitch)"),
    ("r", "gyro_r_rad_s", "rad/s", "ship body rate about z (down, yaw)"),
    ("ref_az", "ref_az_rad", "rad", "azimuth reference at this sample (deck frame, unwrapped)"),
    ("ref_el", "ref_el_rad", "rad", "elevation reference at this sample"),
    ("ref_az_rate", "ref_az_rate_rad_s", "rad/s", "azimuth reference rate"),
    ("ref_el_rate", "ref_el_rate_rad_s", "rad/s", "elevation reference rate"),
    ("ref_az_accel", "ref_az_accel_rad_s2", "rad/s^2", "azimuth reference acceleration"),
    ("ref_el_accel", "ref_el_accel_rad_s2", "rad/s^2", "elevation reference acceleration"),
)


@dataclass(frozen=True)
class KernelSource:
    """The controller update as self-contained static C.

    Attributes
    ----------
    text
        C source: helpers and ``static int <prefix>kernel(const double **arg, double **res,
        int *iw, double *w, int mem)``.
    name
        The kernel function's name.
    sz_arg, sz_res, sz_iw, sz_w
        Sizes of the work arrays CasADi's calling convention needs.
    n_x, n_y, n_u
        State, measurement and command sizes.
    casadi_version
        Version of the CasADi that generated it.
    """

    text: str
    name: str
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int
    n_x: int
    n_y: int
    n_u: int
    casadi_version: str


def _top_level_items(src: str) -> list[str]:
    """Split C source into top-level items (function definitions, declarations), skipping
    preprocessor lines, comments and blank lines outside braces."""
    items: list[str] = []
    cur: list[str] = []
    depth = 0
    for line in src.splitlines():
        s = line.strip()
        if depth == 0 and not cur:
            if not s or s.startswith(("#", "/*", "*", "//")) or s in ("}", 'extern "C" {'):
                continue
        cur.append(line)
        depth += line.count("{") - line.count("}")
        if depth == 0 and (s.endswith("}") or s.endswith(";")):
            items.append("\n".join(cur))
            cur = []
    if cur:
        raise RuntimeError("CasADi's generated C: unbalanced braces at the end of the file")
    return items


def _item_name(item: str) -> str | None:
    head = item.split("{", 1)[0].split("=", 1)[0]
    m = re.search(r"(\w+)\s*(\(|\[)", head)
    return m.group(1) if m else None


def kernel_source(fn, prefix: str = "sdk_") -> KernelSource:
    """CasADi's C for the update ``fn = Function(name, [x, y], [x_next, u])``, post-processed
    into static, dependency-free C99 (see the module docstring).

    Parameters
    ----------
    fn
        ``casadi.Function`` with two dense column-vector inputs and two outputs.
    prefix
        Prefix of every kept identifier (``casadi_fmax`` becomes ``<prefix>fmax``, the update
        ``<prefix>kernel``).

    Raises
    ------
    ValueError
        ``fn`` is not of that form.
    RuntimeError
        CasADi's output is not of the form this post-processing knows (a CasADi version whose
        generated code changed): nothing half-converted is returned.
    """
    import casadi as ca

    if fn.n_in() != 2 or fn.n_out() != 2:
        raise ValueError(f"{fn.name()}: expected a function (x, y) -> (x_next, u)")
    for i in range(2):
        if not (fn.sparsity_in(i).is_dense() and fn.size2_in(i) == 1 and fn.sparsity_out(i).is_dense()):
            raise ValueError(f"{fn.name()}: expected dense column vectors")
    cg = ca.CodeGenerator("seadrive_kernel.c", {"with_header": False, "main": False, "casadi_int": "int",
                                                "with_export": False, "verbose": False})
    cg.add(fn)
    src = cg.dump()
    internal = set(re.findall(r"#define casadi_(\w+) CASADI_PREFIX\(", src))
    if "f0" not in internal:
        raise RuntimeError(f"CasADi {ca.__version__}: generated C without the internal update casadi_f0")
    kept = []
    for item in _top_level_items(src):
        name = _item_name(item)
        if name is None or not name.startswith("casadi_") or name[len("casadi_"):] not in internal:
            continue  # CasADi's public interface, version functions
        if re.match(r"static const casadi_int casadi_s\d+\[", item):
            continue  # sparsity patterns (kept below only if the code uses them)
        kept.append(item)
    body = "\n\n".join(kept)
    for item in _top_level_items(src):  # sparsity arrays the kept code refers to
        name = _item_name(item)
        if name and re.match(r"casadi_s\d+$", name) and re.search(rf"\b{name}\b", body):
            body = item + "\n\n" + body
    text = body
    text = re.sub(r"\bcasadi_real\b", "double", text)
    text = re.sub(r"\bcasadi_int\b", "int", text)
    text = re.sub(r"\bcasadi_f0\b", f"{prefix}kernel", text)
    text = re.sub(r"\bcasadi_(\w+)\b", lambda m: f"{prefix}{m.group(1)}", text)
    # every kept function static (the kernel already is)
    text = re.sub(r"^(?!static )(double|int|void) (\w+)\(", r"static \1 \2(", text, flags=re.M)
    sig = re.compile(rf"(static int {prefix}kernel\(const double\*\* arg, double\*\* res, int\* iw, double\* w, int mem\) {{\n)")
    if not sig.search(text):
        raise RuntimeError(f"CasADi {ca.__version__}: the generated update's signature is not the known one")
    # (void) casts after the function's leading declarations (C89-style order)
    text = sig.sub(lambda m: m.group(1) + "@@DECL@@", text, count=1)
    head, tail = text.split("@@DECL@@", 1)
    lines = tail.split("\n")
    i = 0
    while i < len(lines) and re.match(r"\s+(double|int|const double\*?)\s+\w+[^=(]*;$", lines[i]):
        i += 1
    text = head + "\n".join(lines[:i] + ["  (void)iw;", "  (void)w;", "  (void)mem;"] + lines[i:])
    if re.search(r"\bCASADI_|\bcasadi_", text):
        raise RuntimeError(f"CasADi {ca.__version__}: generated C refers to CasADi symbols left unconverted")
    return KernelSource(
        text=text + "\n", name=f"{prefix}kernel", sz_arg=int(fn.sz_arg()), sz_res=int(fn.sz_res()),
        sz_iw=int(fn.sz_iw()), sz_w=int(fn.sz_w()), n_x=int(fn.size1_in(0)), n_y=int(fn.size1_in(1)),
        n_u=int(fn.size1_out(1)), casadi_version=ca.__version__,
    )


def _comment(text: str, width: int = 92, indent: str = " * ") -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=indent))


def controller_h(ks: KernelSource, *, design_name: str, dt: float, delay_samples: tuple[int, int],
                 torque_max: tuple[float, float], state_names: list[str], title: str) -> str:
    """``controller.h``: the documented API (input, output and state structs, two functions).

    Parameters
    ----------
    ks
        The generated update (:func:`kernel_source`).
    design_name
        The design's name, for the comments.
    dt
        Sample period (s).
    delay_samples
        Measurement delay the controller compensates, per axis (samples).
    torque_max
        Torque limits per axis (N m).
    state_names
        One name per state, for the struct's documentation.
    title
        What the controller is, for the first line.
    """
    if ks.n_y != len(FIELDS) or ks.n_u != 2:
        raise ValueError(f"expected {len(FIELDS)} measurements and 2 torques, got {ks.n_y} and {ks.n_u}")
    if len(state_names) != ks.n_x:
        raise ValueError(f"state_names: expected {ks.n_x}, got {len(state_names)}")
    fields = []
    for name, cf, unit, doc in FIELDS:
        fields.append(f"    /** {name}: {doc} ({unit}) */\n    double {cf};")
    states = "\n".join(f" *   x[{i:2d}] {n}" for i, n in enumerate(state_names))
    g = "SEADRIVE_CTL_H"
    return f"""/* controller.h: the {title} of design "{design_name}", both axes, exported by seadrive.
 *
 * Dependency-free C99 (the C standard library's <math.h> only, link with -lm), no heap, no
 * globals: all state lives in the caller-owned seadrive_ctl_t. One call of seadrive_ctl_step
 * per drive sample, every {dt:.9g} s ({1 / dt:.9g} Hz). See EXPORT.md for the block diagram, the
 * difference equations and what the caller must provide.
 *
 * Call sequence:
 *   seadrive_ctl_t ctl;  seadrive_ctl_in_t in;  seadrive_ctl_out_t out;
 *   seadrive_ctl_init(&ctl);                 before the first sample (and to restart)
 *   every sample: fill `in`, seadrive_ctl_step(&ctl, &in, &out), apply out.torque_*_nm
 *
 * Units SI: rad, rad/s, rad/s^2, N m. Angles in the deck frame (azimuth from the bow,
 * clockwise towards starboard; elevation above the deck plane); body rates in the ship's
 * body frame (x bow, y starboard, z down).
 */
#ifndef {g}
#define {g}

#ifdef __cplusplus
extern "C" {{
#endif

/** Sample period (s). */
#define SEADRIVE_CTL_SAMPLE_TIME_S {float(dt)!r}
/** Measurement delay of the encoder (and gyro) readings the controller compensates, in samples. */
#define SEADRIVE_CTL_DELAY_SAMPLES_AZ {delay_samples[0]}
#define SEADRIVE_CTL_DELAY_SAMPLES_EL {delay_samples[1]}
/** Torque limits applied inside the controller (N m). */
#define SEADRIVE_CTL_TORQUE_MAX_AZ_NM {float(torque_max[0])!r}
#define SEADRIVE_CTL_TORQUE_MAX_EL_NM {float(torque_max[1])!r}
/** Number of controller states. */
#define SEADRIVE_CTL_N_STATE {ks.n_x}

/** The measurements and the reference at one sample (all finite). */
typedef struct {{
{chr(10).join(fields)}
}} seadrive_ctl_in_t;

/** The motor torque commands of one sample, already limited to +-SEADRIVE_CTL_TORQUE_MAX_*_NM. */
typedef struct {{
    /** torque_az_nm: azimuth motor torque command (N m), positive in the axis' positive direction */
    double torque_az_nm;
    /** torque_el_nm: elevation motor torque command (N m) */
    double torque_el_nm;
}} seadrive_ctl_out_t;

""" + _h_state_and_api(ks, states, g)


def _h_state_and_api(ks: KernelSource, states: str, g: str) -> str:
    """The state struct and the two functions of the cascade's ``controller.h``."""
    return f"""/** Controller state, owned by the caller; set by seadrive_ctl_init only.
 *
 * x (the state, SI):
{states}
 * x_next, arg, res, iw, w: work space of one step (fixed sizes, no heap).
 */
typedef struct {{
    double x[{ks.n_x}];
    double x_next[{ks.n_x}];
    const double *arg[{max(ks.sz_arg, 1)}];
    double *res[{max(ks.sz_res, 1)}];
    int iw[{max(ks.sz_iw, 1)}];
    double w[{max(ks.sz_w, 1)}];
}} seadrive_ctl_t;

/** Reset to the initial state (before the first sample; the first step takes its encoder
 *  and gyro readings as the previous ones, so the controller starts without a kick). */
void seadrive_ctl_init(seadrive_ctl_t *s);

/** One sample: the measurements in, the torque commands out. Returns 0 (nonzero only if the
 *  generated update reports an error, which this controller never does). */
int seadrive_ctl_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, seadrive_ctl_out_t *out);

#ifdef __cplusplus
}} /* extern "C" */
#endif

#endif /* {g} */
"""


def controller_c(ks: KernelSource, *, design_name: str, source_note: str) -> str:
    """``controller.c``: the generated update and the two API functions around it.

    Parameters
    ----------
    ks
        The generated update (:func:`kernel_source`).
    design_name
        The design's name, for the comments.
    source_note
        Where the update comes from (one line of the file's head comment).
    """
    ys = "\n".join(f"    y[{i}] = in->{cf};" for i, (_n, cf, _u, _d) in enumerate(FIELDS))
    return f"""/* controller.c: design "{design_name}", exported by seadrive.
 *
 * The update below (sdk_kernel) was generated by CasADi {ks.casadi_version}'s C code generator from
 * {source_note}
 * the same function the simulator compiles into its closed loop. Do not edit it: export again.
 */
#include "controller.h"

#include <math.h>

/* ---- generated by CasADi (post-processed: static, no CasADi runtime) ---------------- */
{ks.text}
/* ---- the API --------------------------------------------------------------------- */
void seadrive_ctl_init(seadrive_ctl_t *s)
{{
    int i;
    for (i = 0; i < SEADRIVE_CTL_N_STATE; ++i) {{
        s->x[i] = 0.0;
        s->x_next[i] = 0.0;
    }}
}}

int seadrive_ctl_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, seadrive_ctl_out_t *out)
{{
    double y[{ks.n_y}];
    double u[{ks.n_u}];
    int i;
    int rc;
{ys}
    s->arg[0] = s->x;
    s->arg[1] = y;
    s->res[0] = s->x_next;
    s->res[1] = u;
    rc = {ks.name}(s->arg, s->res, s->iw, s->w, 0);
    for (i = 0; i < SEADRIVE_CTL_N_STATE; ++i) {{
        s->x[i] = s->x_next[i];
    }}
    out->torque_az_nm = u[0];
    out->torque_el_nm = u[1];
    return rc;
}}
"""


def makefile() -> str:
    """The export's ``Makefile``: ``libseadrive_ctl.a`` and ``replay`` with the strict flags."""
    flags = " ".join(STRICT_CFLAGS)
    return f"""# Builds the exported controller: libseadrive_ctl.a (controller.c) and replay (the back-to-back
# test against the simulator's run: ./replay replay.csv). Plain C99 with libm.
CC ?= cc
CFLAGS ?= {flags}
AR ?= ar

all: libseadrive_ctl.a replay

controller.o: controller.c controller.h
\t$(CC) $(CFLAGS) -c controller.c -o controller.o

libseadrive_ctl.a: controller.o
\t$(AR) rcs libseadrive_ctl.a controller.o

replay: replay.c controller.h libseadrive_ctl.a
\t$(CC) $(CFLAGS) replay.c libseadrive_ctl.a -lm -o replay

check: replay
\t./replay replay.csv

clean:
\trm -f controller.o libseadrive_ctl.a replay

.PHONY: all check clean
"""


#: The row parser of both exports' ``replay.c`` (``NCOL`` numbers, comma-separated).
REPLAY_PARSE_ROW_C = r"""static int parse_row(char *line, double *r)
{
    char *p = line;
    char *end;
    int i;
    for (i = 0; i < NCOL; ++i) {
        r[i] = strtod(p, &end);
        if (end == p) return 0;
        p = end;
        while (*p == ' ' || *p == '\t') ++p;
        if (i < NCOL - 1) {
            if (*p != ',') return 0;
            ++p;
        }
    }
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') ++p;
    return *p == '\0';
}"""


#: ``replay.c`` of the cascade export (``@NCOL@``: columns per row, ``@YS@``: the input assignments).
_REPLAY_C = """/* replay.c: back-to-back test of the exported controller against the simulator.
 *
 * ./replay replay.csv   steps the controller over every row of the file (the inputs the
 * simulator's controller saw in one closed-loop run) and compares its torques with the
 * simulator's. Prints samples=N max_abs_error_nm=X mean_step_ns=Y; exit status 0 when X is
 * within the tolerance stated in the file's header (tolerance_nm = ...), 1 when not, 2 when the
 * file cannot be read. The step time is the mean over all samples of the steps alone (wall
 * clock, CLOCK_MONOTONIC; the file is read and parsed before the clock starts).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>

#include "controller.h"

#define NCOL @NCOL@

@PARSE_ROW@

int main(int argc, char **argv)
{
    FILE *f;
    char line[4096];
    double tol = -1.0;
    double *rows = NULL;
    double *torque = NULL;
    size_t n = 0, cap = 0, k;
    int header_seen = 0;
    seadrive_ctl_t ctl;
    seadrive_ctl_in_t in;
    seadrive_ctl_out_t out;
    struct timespec t0, t1;
    double max_err = 0.0, ns;

    if (argc != 2) {
        fprintf(stderr, "usage: %s replay.csv\\n", argv[0]);
        return 2;
    }
    f = fopen(argv[1], "r");
    if (f == NULL) {
        perror(argv[1]);
        return 2;
    }
    while (fgets(line, (int)sizeof line, f) != NULL) {
        if (line[0] == '#') {
            const char *p = strstr(line, "tolerance_nm =");
            if (p != NULL) tol = strtod(p + strlen("tolerance_nm ="), NULL);
            continue;
        }
        if (!header_seen) {  /* the column names */
            header_seen = 1;
            continue;
        }
        if (n == cap) {
            double *grown;
            cap = cap ? 2 * cap : 4096;
            grown = (double *)realloc(rows, cap * NCOL * sizeof(double));
            if (grown == NULL) {
                fprintf(stderr, "%s: out of memory\\n", argv[1]);
                free(rows);
                fclose(f);
                return 2;
            }
            rows = grown;
        }
        if (!parse_row(line, rows + n * NCOL)) {
            fprintf(stderr, "%s: malformed row %lu (expected %d comma-separated numbers)\\n", argv[1],
                    (unsigned long)(n + 1), NCOL);
            free(rows);
            fclose(f);
            return 2;
        }
        ++n;
    }
    fclose(f);
    if (n == 0 || !(tol >= 0.0)) {
        fprintf(stderr, "%s: no rows, or no 'tolerance_nm =' in the header\\n", argv[1]);
        free(rows);
        return 2;
    }
    torque = (double *)malloc(2 * n * sizeof(double));
    if (torque == NULL) {
        free(rows);
        return 2;
    }
    seadrive_ctl_init(&ctl);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        const double *r = rows + k * NCOL;
@YS@
        seadrive_ctl_step(&ctl, &in, &out);
        torque[2 * k] = out.torque_az_nm;
        torque[2 * k + 1] = out.torque_el_nm;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    for (k = 0; k < n; ++k) {
        const double *r = rows + k * NCOL;
        double e0 = fabs(torque[2 * k] - r[NCOL - 2]);
        double e1 = fabs(torque[2 * k + 1] - r[NCOL - 1]);
        if (!(e0 <= max_err)) max_err = e0;  /* a NaN counts as an error */
        if (!(e1 <= max_err)) max_err = e1;
    }
    ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
    printf("samples=%lu max_abs_error_nm=%.3g mean_step_ns=%.1f\\n", (unsigned long)n, max_err, ns);
    free(rows);
    free(torque);
    return max_err <= tol ? 0 : 1;
}
"""


def replay_c(n_in: int = len(FIELDS)) -> str:
    """``replay.c``: reads ``replay.csv`` (``#`` header lines, one with ``tolerance_nm =``; a
    column-name line; rows ``t_s, inputs..., torque_az_nm, torque_el_nm``), steps the
    controller over every row, prints ``samples=N max_abs_error_nm=X mean_step_ns=Y`` and
    exits 1 when ``X`` exceeds the tolerance (2 on a malformed file).

    Parameters
    ----------
    n_in
        Number of controller inputs per row (the columns between ``t_s`` and the torques).
    """
    ys = "\n".join(f"        in.{cf} = r[{1 + i}];" for i, (_n, cf, _u, _d) in enumerate(FIELDS))
    ncol = 1 + n_in + 2
    return _REPLAY_C.replace("@PARSE_ROW@", REPLAY_PARSE_ROW_C).replace("@NCOL@", str(ncol)).replace("@YS@", ys)


#: A two-function shim compiled beside ``controller.c`` for the software-in-the-loop run, so that
#: Python passes flat arrays (``y`` in :data:`~seadrive.controllers.base.Y_LAYOUT` order) instead of
#: the struct.
SIL_SHIM = "\n".join([
    '#include "controller.h"',
    "",
    "unsigned long seadrive_sil_size(void) { return (unsigned long)sizeof(seadrive_ctl_t); }",
    "",
    "int seadrive_sil_step(seadrive_ctl_t *s, const double *y, double *u)",
    "{",
    "    seadrive_ctl_in_t in;",
    "    seadrive_ctl_out_t out;",
    "    int rc;",
    *(f"    in.{cf} = y[{i}];" for i, (_n, cf, _u, _d) in enumerate(FIELDS)),
    "    rc = seadrive_ctl_step(s, &in, &out);",
    "    u[0] = out.torque_az_nm;",
    "    u[1] = out.torque_el_nm;",
    "    return rc;",
    "}",
    "",
])


@contextlib.contextmanager
def private_dir():
    """A fresh temporary folder only we can read and write (mode 0700), removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="seadrive-export-") as tmp:
        os.chmod(tmp, 0o700)
        yield tmp


def compile_private(sources: dict[str, str], *, shared: bool, output: str, cflags: tuple[str, ...] = CFLAGS,
                    extra: tuple[str, ...] = ()) -> tuple[tempfile.TemporaryDirectory, Path]:
    """Write ``sources`` (file name -> text) into a fresh private temporary folder (mode 0700,
    ours alone), compile every ``.c`` there with ``cflags`` and return the folder (keep it
    alive while the result is used) and the built file.

    Parameters
    ----------
    sources
        Files to write, e.g. ``{"controller.c": ..., "controller.h": ...}``.
    shared
        Build a shared library (``-fPIC -shared``) instead of an executable.
    output
        Name of the built file inside the folder.
    cflags, extra
        Compiler flags; extra arguments after the sources (libraries).

    Raises
    ------
    RuntimeError
        No C compiler (``$CC`` or ``gcc``) on ``PATH``, or the compilation failed (the
        compiler's first lines in the message).
    """
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise RuntimeError(f"no C compiler {cc!r} on PATH")
    tmp = tempfile.TemporaryDirectory(prefix="seadrive-export-")
    folder = Path(tmp.name)
    os.chmod(folder, 0o700)
    for name, text in sources.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)  # an MPC export's osqp/ folders
        (folder / name).write_text(text)
    cs = [str(folder / n) for n in sources if n.endswith(".c")]
    out = folder / output
    cmd = [cc, *cflags, *(("-fPIC", "-shared") if shared else ()), *cs, "-o", str(out), *extra, "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=folder)
    if r.returncode != 0:
        tmp.cleanup()
        raise RuntimeError(f"compiling {', '.join(n for n in sources if n.endswith('.c'))} failed: "
                           f"{r.stderr.strip()[:800]}")
    return tmp, out


def load_library(path: Path) -> ctypes.CDLL:
    """Load a shared library built by :func:`compile_private` (a folder only we can write).

    Parameters
    ----------
    path
        The library; its folder must be ours and not writable by group or others.

    Raises
    ------
    RuntimeError
        The folder is not private.
    """
    st = os.stat(path.parent)
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise RuntimeError(f"{path.parent}: not a private folder; refusing to load {path.name} from it")
    return ctypes.CDLL(str(path))
