"""The MPC grid: ``seadrive simulate designs/tushev2015_mpc.toml --grid`` as a user runs it.

160 points (``[study]`` of tushev2015), each a 60 s closed loop of the OSQP MPC stepped from
Python at 2 kHz (a solve at 500 Hz), in ``[simulation] workers`` processes (default one per
core) forked from the process that built the simulator. A fresh per-user cache folder
(nothing compiled or cached), a new output folder. ``details``: the CPU time of the command
and its children, the processes, the points' own wall time. Not run with ``--quick`` (it
takes minutes): the entry then has no value.

    python benchmarks/mpc_grid.py
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from _common import entry, main_of
from iteration import timed


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entry (``benchmarks/_common.py``)."""
    label = "seadrive simulate tushev2015_mpc --grid (160 points), wall"
    if quick:
        return [entry("mpc_grid_s", label, None, "s", target=("<=", 120.0), note="not run with --quick")]
    with tempfile.TemporaryDirectory(prefix="seadrive-grid-") as tmp:
        tmp = Path(tmp)
        wall, cpu = timed(["simulate", "designs/tushev2015_mpc.toml", "--grid", "--out", str(tmp / "g"), "-q"],
                          tmp / "cache")
        doc = json.loads((tmp / "g" / "simulate_grid.json").read_text())
    return [entry("mpc_grid_s", label, wall, "s", target=("<=", 120.0),
                  details={"cpu_s": cpu, "workers": doc.get("workers"), "points_wall_s": doc.get("wall_s")})]


def main() -> None:
    main_of(run, __doc__, "no run (the entry without a value)")


if __name__ == "__main__":
    main()
