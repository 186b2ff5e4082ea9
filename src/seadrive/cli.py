"""The ``seadrive`` command line: one sub-command per job, each a thin wrapper over the library.

Every command takes a design file, writes into ``--out`` (default ``results/<design>/``)
atomically, refuses to overwrite a finished result without ``--force``, and ends a bad
design file with one line on stderr and exit status 2 (never a traceback).

Each job is a function ``job_<name>(design, folder, *, quiet, ...) -> dict`` that the
report reuses; the ``cmd_<name>`` functions only parse arguments.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from numpy.linalg import LinAlgError

from .config.errors import DesignError
from .io.console import _say
from .io.lock import release_all
from .jobs.base import _DRY_RUN, _WAIT, DryRunDone
from .jobs.compare import _compare_args, cmd_compare
from .jobs.design import cmd_design
from .jobs.disturbances import cmd_disturbances
from .jobs.models import cmd_models
from .jobs.reference import _reference_args, cmd_reference
from .jobs.report import _report_args, cmd_report
from .jobs.simulate import _simulate_args, cmd_simulate
from .jobs.sweep import _sweep_args, cmd_sweep
from .jobs.tune import _tune_args, cmd_tune

__all__ = [
    "main",
]


# --------------------------------------------------------------------------------------
# parser
# --------------------------------------------------------------------------------------
def _common(p: argparse.ArgumentParser, multi: bool = False) -> None:
    if multi:
        p.add_argument("design", metavar="DESIGN", nargs="+", help="two or more design files (TOML)")
        out_help = "output folder (default: results/compare-<name>-<name>.../)"
    else:
        p.add_argument("design", metavar="DESIGN", help="design file (TOML), e.g. designs/tushev2015.toml")
        out_help = "output folder (default: results/<design name>/)"
    p.add_argument("--out", metavar="DIR", default=None, help=out_help)
    p.add_argument("--force", action="store_true", help="overwrite finished results in the output folder")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors; no progress bars")
    p.add_argument("--no-cache", action="store_true",
                   help="compute every job anew instead of reusing a result whose inputs and code are unchanged")
    p.add_argument(
        "--dry-run", action="store_true",
        help="run every check of the real run (design, the files it names, size, output folder), then stop "
             "without computing or writing anything",
    )
    p.add_argument("--wait", action="store_true",
                   help="when another seadrive run is writing into the output folder, wait for it to end "
                   "(default: stop at once with one line)")
    p.add_argument("--max-memory", metavar="SIZE", default=None,
                   help="refuse a job estimated to need more memory than SIZE bytes (e.g. 8G, 500M; default: "
                        "the memory available on this machine)")
    p.add_argument("--max-hours", type=float, metavar="H", default=None,
                   help="refuse a job estimated to run longer than H hours of wall time (1 h = 3600 s; default: no limit)")


_MULTI_DESIGN = {"compare"}  # commands that take several design files


_EPILOG = """\
every command:
  seadrive COMMAND DESIGN [--out DIR] [--force] [--quiet] [--dry-run] [--wait]
                          [--max-memory SIZE] [--max-hours H]
  results go to --out DIR (default results/<design name>/); a finished result is never
  overwritten without --force; files are written atomically (temp file + rename).
  One run at a time per output folder (a lock): another run into it stops at once, or
  with --wait waits for the first to end.
  Progress bars (stderr) only when attached to a terminal and without --quiet.
  Before any work each command estimates the memory (and time) of its jobs and refuses
  one above the memory available on the machine, --max-memory or --max-hours, naming the
  estimate and the key to change; --dry-run makes every check and writes nothing.

units: SI inside (rad, s, N*m, kg*m^2); keys and options that are not SI say so in their
  name (amplitude_deg, period_s, speed_max_deg_s, error_arcsec, sample_rate_hz).

exit status: 0 done, 2 bad design file or refused output folder (one line on stderr
  naming the file, the key and what was expected), 1 I/O error, 130 interrupted.

examples:
  seadrive report designs/tushev2015.toml          # the whole design review, report.html
  seadrive disturbances designs/tushev2015.toml -q # the paper's Table III, JSON + PNG only
  seadrive compare designs/a.toml designs/b.toml   # side by side
  seadrive COMMAND --help                          # that command's options
"""


COMMANDS: list[tuple[str, str, Callable[[argparse.ArgumentParser], None] | None, Callable[[argparse.Namespace], int]]] = [
    (
        "disturbances",
        "the paper's study: max and mean |M| of the ship-motion torques over the [study] grid "
        "(Table III), disturbances.json and surface PNGs",
        None,
        cmd_disturbances,
    ),
    (
        "reference",
        "deck-frame reference of the [study] grid (or the [target]) under the ship's motion: axis rate, "
        "acceleration and motor torque demand (N·m) against the [drive] limits, the highest trackable "
        "elevation per azimuth; reference.json and demand/feasibility PNGs",
        _reference_args,
        cmd_reference,
    ),
    (
        "report",
        "the design-review report: runs every command the design supports into the output folder "
        "and writes one self-contained report.html (figures embedded, opens from disk) beside their JSON",
        _report_args,
        cmd_report,
    ),
    (
        "compare",
        "key numbers and figures of two or more designs side by side (parameters that differ, "
        "disturbance torques in N·m, margins, pointing error in arcsec, peak torque in N·m): "
        "compare.html and compare.json; each design's results in a subfolder",
        _compare_args,
        cmd_compare,
    ),
    (
        "models",
        "state-space models of the azimuth and elevation drives: models.json (poles, zeros, DC gain, "
        "resonance per study elevation) and Bode PNGs of the plant family (constant vs variable J_az)",
        None,
        cmd_models,
    ),
    (
        "sweep",
        "Monte Carlo campaign over the [sweep] seeds x sea states x headings x targets: one JSON "
        "line per finished case (sweep.jsonl, resumable with --resume), local processes or a Dask "
        "cluster (--dask), summary with 95 percent confidence intervals and PNGs",
        _sweep_args,
        cmd_sweep,
    ),
    (
        "simulate",
        "closed-loop sampled-data simulation (nonlinear plant, controller at the drive rate, sensors, all "
        "loads): pointing error in arcsec (los, total_los, azimuth, elevation), simulate.json, "
        "timeseries.csv, PNGs; --grid for the whole study, --compare-inertia for constant vs variable J_az",
        _simulate_args,
        cmd_simulate,
    ),
    (
        "design",
        "synthesise the cascaded speed-PI/position-P controllers from [controller.cascade] (notch, disturbance "
        "observer, feed-forward), margins/Ms/Mt per elevation on the variable-J plant, constant vs scheduled; "
        "design.json, Bode/Nyquist/step/sensitivity/margin PNGs, predicted tracking error (arcsec)",
        None,
        cmd_design,
    ),
    (
        "tune",
        "tune the cascade's [controller.cascade.<axis>] targets and ratios (or --controller lqg: the LQG's weights) "
        "by optimisation: the predicted worst-case LOS error (arcsec) over the study's elevations and the [tune] "
        "uncertainty set, every margin a hard constraint at every plant; tuned.toml (a design fragment), tune.json, "
        "cost/margin/spectrum PNGs",
        _tune_args,
        cmd_tune,
    ),
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="seadrive",
        description="Control design for telescope drives on a ship's deck without a stabilised platform. "
        "SI units inside; degrees and arcseconds only where an option says so.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    try:
        from importlib.metadata import version

        parser.add_argument("--version", action="version", version=f"seadrive {version('seadrive')}")
    except Exception:  # pragma: no cover (not installed)
        pass
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, help_text, add_args, func in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        _common(p, multi=name in _MULTI_DESIGN)
        if add_args is not None:
            add_args(p)
        p.set_defaults(func=func)
    from .jobs.export import add_parsers as export_parsers  # seadrive export

    export_parsers(sub)
    from .jobs.identify import (
        add_parsers as identify_parsers,  # seadrive experiment, seadrive identify
    )

    identify_parsers(sub)
    return parser


_PARSER: list[argparse.ArgumentParser] = []


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``seadrive`` console script; returns the exit status."""
    if not _PARSER:  # built once per process (in-process callers: tests, notebooks)
        _PARSER.append(build_parser())
    args = _PARSER[0].parse_args(argv)
    token = _DRY_RUN.set(bool(getattr(args, "dry_run", False)))
    wait_token = _WAIT.set(bool(getattr(args, "wait", False)))
    try:
        if args.dry_run:  # nothing is computed: no thread pool to limit (finding the BLAS libraries costs ~20 ms)
            return int(args.func(args) or 0)
        from threadpoolctl import threadpool_limits

        # one BLAS thread: the matrices here are small and OpenBLAS's threads contend with
        # the grid's worker processes and anything else on the machine
        with threadpool_limits(limits=1, user_api="blas"):
            return int(args.func(args) or 0)
    except DryRunDone as done:
        _say(args.quiet, f"{_designs_text(args)}: valid; output folder {done} is free (dry run, nothing computed)")
        return 0
    except DesignError as exc:
        print(f"seadrive: error: {_one_line(exc, args)}", file=sys.stderr)
        return 2
    except (ArithmeticError, LinAlgError) as exc:  # a safety net: values no check foresaw
        print(f"seadrive: error: {_designs_text(args)}: {args.command}: numerical failure ({exc.__class__.__name__}: "
              f"{' '.join(str(exc).split())}): expected design values the models can handle", file=sys.stderr)
        return 2
    except OSError as exc:  # an output folder that cannot be created or written, a full disk
        print(f"seadrive: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("seadrive: interrupted", file=sys.stderr)
        return 130
    finally:
        _DRY_RUN.reset(token)
        _WAIT.reset(wait_token)
        release_all()  # the output folders' locks, held for the run


def _one_line(exc: DesignError, args: argparse.Namespace) -> str:
    """The message on one line, naming the design file when the code that raised it could not."""
    msg = " ".join(str(exc).split("\n"))
    d = getattr(args, "design", None)
    files = [str(x) for x in (d if isinstance(d, list) else [d]) if x]
    if files and not any(f in msg for f in files) and not msg.startswith("--"):
        msg = f"{files[0]}: {msg}"
    return msg


def _designs_text(args: argparse.Namespace) -> str:
    d = getattr(args, "design", "")
    return ", ".join(map(str, d)) if isinstance(d, list) else str(d)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
