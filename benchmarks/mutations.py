"""Mutation check of the rewritten tests: each listed bug must make its tests FAIL.

For every mutation of ``tests/mutations.toml`` (a file, an exact original snippet, its
replacement, the pytest node ids expected to fail): the repository's files (``git ls-files``,
tracked and new) are copied to a private temporary folder, the snippet is replaced there (the
worktree is never edited), and the named tests run there, sequentially, with
``PYTHONPATH=<copy>/src`` so that ``import seadrive`` is the mutated copy (checked before the
tests run). A mutation is

- ``killed`` when every named test fails (pytest exit status 1, each node id among the failures),
- ``partly`` when only some of them fail,
- ``survived`` when all pass (the test is weak),
- ``error`` when pytest could not run them (collection error, usage error) and ``timeout``.

First the union of the named tests runs once on an unmutated copy (``baseline``): it must pass,
else a failure under a mutation would prove nothing. All runs share one private compiled-code
cache (``SEADRIVE_CACHE``, ``mkdtemp``, removed at the end; entries are content-addressed, so
a mutated closed loop is compiled anew) and the result cache is off.

Usage::

    .venv/bin/python benchmarks/mutations.py [--only ID,ID] [--list tests/mutations.toml]
                                              [--out benchmarks/mutations.json] [--no-baseline]

Standalone (``make mutations``), not a ``make bench`` entry: it runs tests, minutes of them.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LIST = ROOT / "tests" / "mutations.toml"
OUT = ROOT / "benchmarks" / "mutations.json"
FIELDS = ("id", "guards", "file", "original", "replacement", "tests", "reason")


def load(path: Path = LIST) -> list[dict[str, Any]]:
    """The mutations of ``path``, each checked for its fields (``ValueError`` naming the entry)."""
    muts = tomllib.loads(path.read_text())["mutation"]
    seen = set()
    for i, m in enumerate(muts):
        missing = [f for f in FIELDS if f not in m]
        if missing:
            raise ValueError(f"{path}: mutation {i} ({m.get('id', '?')}): missing {missing}")
        if m["id"] in seen:
            raise ValueError(f"{path}: mutation id {m['id']!r} twice")
        seen.add(m["id"])
        if not m["tests"] or m["original"] == m["replacement"]:
            raise ValueError(f"{path}: mutation {m['id']}: no tests, or the replacement changes nothing")
    return muts


def _files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return [f for f in out.splitlines() if f and (ROOT / f).is_file()]


def copy_repo(dest: Path, files: list[str]) -> None:
    """The repository's files (as ``git ls-files -co --exclude-standard`` lists them) under ``dest``."""
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dest / f)


def apply(dest: Path, m: dict[str, Any]) -> None:
    """Replace the mutation's original snippet (it must occur exactly once) in the copy."""
    p = dest / m["file"]
    text = p.read_text()
    n = text.count(m["original"])
    if n != 1:
        raise ValueError(f"mutation {m['id']}: the original occurs {n} times in {m['file']} (expected once)")
    p.write_text(text.replace(m["original"], m["replacement"]))


def _env(copy: Path, cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(PYTHONPATH=str(copy / "src"), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               SEADRIVE_CACHE=str(cache), SEADRIVE_RESULT_CACHE="off", MPLBACKEND="Agg",
               PYTHONDONTWRITEBYTECODE="1")
    return env


_FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.M)


def run_tests(copy: Path, tests: list[str], cache: Path, timeout_s: float) -> dict[str, Any]:
    """Run ``tests`` in ``copy`` (one pytest process, no workers); exit status, failures, time."""
    env = _env(copy, cache)
    where = subprocess.run([sys.executable, "-c", "import seadrive; print(seadrive.__file__)"], cwd=copy, env=env,
                           capture_output=True, text=True, check=False).stdout.strip()
    if not where.startswith(str(copy / "src")):
        raise RuntimeError(f"import seadrive in the copy gives {where!r}, not the copy's source")
    cmd = [sys.executable, "-m", "pytest", "-q", "-rfE", "-p", "no:cacheprovider", "-p", "no:xdist",
           "--tb=line", *tests]
    t0 = time.perf_counter()
    # its own process group: a timeout or a stopped run ends pytest and what it started (Chromium, kernels)
    p = subprocess.Popen(cmd, cwd=copy, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        out, _ = p.communicate(timeout=timeout_s)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, rc = p.communicate()[0], None
    except BaseException:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        raise
    dt = time.perf_counter() - t0
    failed = sorted(set(_FAILED.findall(out)))
    tail = [ln for ln in out.strip().splitlines() if ln.strip()][-12:]
    return {"returncode": rc, "failed": failed, "seconds": round(dt, 1), "tail": tail}


def verdict(tests: list[str], res: dict[str, Any]) -> str:
    """killed / partly / survived / error / timeout of one mutation's run."""
    rc = res["returncode"]
    if rc is None:
        return "timeout"
    if rc == 0:
        return "survived"
    if rc != 1:
        return "error"

    def hit(t: str) -> bool:  # a named test, or (for a function) any of its parametrised cases
        return any(f == t or f.startswith(t + "[") for f in res["failed"])

    n = sum(hit(t) for t in tests)
    return "killed" if n == len(tests) else ("partly" if n else "error")


def _commit() -> str:
    p = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=False)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True, check=False).stdout.strip()
    return p.stdout.strip() + ("+changes" if dirty else "")


def table(doc: dict[str, Any]) -> str:
    """The README's result table (markdown) of a summary written by :func:`main`."""
    lines = ["| mutation (the bug) | file | test(s) that must fail | result |", "| --- | --- | --- | --- |"]
    for r in doc["mutations"]:
        tests = "<br>".join(f"`{t.split('::')[0].removeprefix('tests/')}::{t.split('::')[1]}`" for t in r["tests"])
        lines.append(f"| `{r['id']}`: {r['reason']} | `{r['file'].removeprefix('src/seadrive/')}` | {tests} | "
                     f"{r['status']} ({r['seconds']:.0f} s) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", type=Path, default=LIST, help="the mutation list (TOML)")
    ap.add_argument("--only", default="", help="comma-separated mutation ids (default: all)")
    ap.add_argument("--out", type=Path, default=OUT, help="the JSON summary written")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run of the named tests")
    ap.add_argument("--timeout-s", type=float, default=1800.0, help="per pytest run (s)")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out's summary and stop")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return 0
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stopped: the temporary folders are still removed
    muts = load(args.list)
    if args.only:
        want = set(args.only.split(","))
        unknown = want - {m["id"] for m in muts}
        if unknown:
            ap.error(f"unknown mutation ids: {sorted(unknown)}")
        muts = [m for m in muts if m["id"] in want]
    files = _files()
    cache = Path(tempfile.mkdtemp(prefix="seadrive-mutations-cache-"))  # 0700, this run's only
    doc: dict[str, Any] = {"date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "commit": _commit(),
                           "list": str(args.list.relative_to(ROOT) if args.list.is_relative_to(ROOT) else args.list),
                           "baseline": None, "mutations": []}
    try:
        if not args.no_baseline:
            tests = sorted({t for m in muts for t in m["tests"]})
            with tempfile.TemporaryDirectory(prefix="seadrive-mutant-") as tmp:
                copy_repo(Path(tmp), files)
                print(f"baseline: {len(tests)} tests on the unmutated copy ...", flush=True)
                res = run_tests(Path(tmp), tests, cache, args.timeout_s)
            doc["baseline"] = {"tests": tests, **res, "passed": res["returncode"] == 0}
            print(f"  baseline {'passed' if res['returncode'] == 0 else 'FAILED'} in {res['seconds']} s", flush=True)
            if res["returncode"] != 0:
                print("\n".join(res["tail"]), file=sys.stderr)
        for m in muts:
            with tempfile.TemporaryDirectory(prefix="seadrive-mutant-") as tmp:
                copy_repo(Path(tmp), files)
                apply(Path(tmp), m)
                print(f"{m['id']}: {m['file']} -> {', '.join(m['tests'])} ...", flush=True)
                res = run_tests(Path(tmp), m["tests"], cache, args.timeout_s)
            v = verdict(m["tests"], res)
            print(f"  {v} in {res['seconds']} s" + (f": {', '.join(res['failed'])}" if res["failed"] else ""), flush=True)
            doc["mutations"].append({k: m[k] for k in ("id", "guards", "file", "tests", "reason")}
                                    | {"status": v, "commit": _commit(), **res})
            args.out.write_text(json.dumps(doc, indent=1) + "\n")  # after each one: a partial run keeps its results
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    counts = {s: sum(r["status"] == s for r in doc["mutations"]) for s in ("killed", "partly", "survived", "error", "timeout")}
    doc["summary"] = counts
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    others = ", ".join(f"{k} {v}" for k, v in counts.items() if k != "killed" and v)
    print(f"{counts['killed']} of {len(doc['mutations'])} mutations killed" + (f" ({others})" if others else "")
          + f"; {args.out}")
    base_ok = doc["baseline"] is None or doc["baseline"]["passed"]
    return 0 if base_ok and counts["killed"] == len(doc["mutations"]) else 1


if __name__ == "__main__":
    sys.exit(main())
