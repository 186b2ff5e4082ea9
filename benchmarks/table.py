"""Render ``benchmarks/results.json`` as the README's performance section (Markdown).

    python benchmarks/table.py [results.json]            # print the section
    python benchmarks/table.py --update README.md        # replace the section between the markers

The README holds the section between ``<!-- bench:start -->`` and ``<!-- bench:end -->``;
``--update`` rewrites only that part, so the README's numbers are results.json's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
START, END = "<!-- bench:start -->", "<!-- bench:end -->"


def fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "n/a"
    a = abs(v)
    if unit == "x":
        s = f"{v:,.0f}" if a >= 100 else f"{v:.1f}" if a >= 10 else f"{v:.2f}"
        return s + "×"
    if unit == "us" and a >= 1e6:
        return f"{v / 1e6:.2f} s"
    if unit == "us" and a >= 1000:
        return f"{v / 1000:.2f} ms"
    if unit == "s" and a < 0.1:
        return f"{v * 1000:.1f} ms"
    s = f"{v:,.0f}" if a >= 100 else f"{v:.1f}" if a >= 10 else f"{v:.3g}"
    return f"{s} {'µs' if unit == 'us' else unit}".strip()


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(doc: dict) -> str:
    ents = doc["entries"]
    loads = [x for i in doc["modules"].values() for x in (i["load_average_start"][0], i["load_average_end"][0])]
    lines = [
        f"Measured by `make bench` on {doc['created'][:10]} ({doc['machine']['cpus']} shared cores, 1-minute load average "
        f"{min(loads):.1f}-{max(loads):.1f} during the runs; medians of wall time, in parentheses of process CPU time, which the load inflates less){' — QUICK RUN, not for quoting' if doc.get('quick') else ''}. "
        "Generated from `benchmarks/results.json` by `benchmarks/table.py`.",
        "",
        "| benchmark | figure | value | target | |",
        "| --- | --- | --- | --- | --- |",
    ]
    for e in ents:
        if e["kind"] == "ratio":
            continue
        t = e.get("target")
        tgt = f"{t['op']} {fmt(t['value'], e['unit'])}" if t else ""
        verdict = {True: "met", False: "**missed**", None: ""}[e.get("met")]
        val = fmt(e["value"], e["unit"]) if e["value"] is not None else f"n/a ({e.get('note', '')})"
        cpu = (e.get("details") or {}).get("cpu_median_us")
        if cpu is not None and e["unit"] == "us":
            val += f" (CPU {fmt(cpu, 'us')})"
        cpu_s = (e.get("details") or {}).get("cpu_s")  # a command's CPU time, its children included
        if cpu_s is not None and e["unit"] == "s" and e["value"] is not None:
            val += f" (CPU {fmt(cpu_s, 's')})"
        lines.append(f"| {e['benchmark']} | {_cell(e['label'])} | {_cell(val)} | {tgt} | {verdict} |")
    lines += ["", "Ratios on equal work (the first-named side's time over the second's; peers over seadrive):", "",
              "| ratio | value | target | equal work | what differs |", "| --- | --- | --- | --- | --- |"]
    for e in ents:
        if e["kind"] != "ratio":
            continue
        t = e.get("target")
        tgt = f"{t['op']} {fmt(t['value'], 'x')} ({'met' if e.get('met') else '**missed**'})" if t and e.get("met") is not None else ""
        rc = (e.get("details") or {}).get("ratio_of_cpu_medians")
        val = fmt(e["value"], "x") + (f" (CPU {fmt(rc, 'x')})" if rc is not None else "")
        lines.append(f"| {_cell(e['label'])} | {val} | {tgt} | {_cell(e['equal_work'])} | {_cell(e.get('differs', ''))} |")
    return "\n".join(lines) + "\n"


def update(readme: Path, section: str) -> None:
    text = readme.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{readme}: no {START} ... {END} markers")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{START}\n{section}{END}{tail}"
    fd, tmp = tempfile.mkstemp(dir=readme.parent, prefix=f".{readme.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(new)
    os.replace(tmp, readme)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default=str(HERE / "results.json"))
    ap.add_argument("--update", metavar="README", help="rewrite the section between the markers of this file")
    args = ap.parse_args()
    doc = json.loads(Path(args.results).read_text())
    section = render(doc)
    if args.update:
        update(Path(args.update), section)
    else:
        sys.stdout.write(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
