"""The OSQP MPC's step inside the simulator against the same steps outside it: the gap named.

``seadrive simulate designs/tushev2015_mpc.toml`` reports the MPC's time per solve (the
controller's own ``stats.solve_s``: from the measurement to the torque: elevation model,
reference window, observer, friction feed-forward model, QP data, OSQP, reading the plan)
well above ``benchmarks/mpc.py``'s closed-loop figure. All in one process, on the same
design:

1. ``in_simulator``: a run of ``tushev2015_mpc`` (``seconds`` simulated), the median of the
   MPC's per-solve times after the first 100 solves. Every measurement the controller saw
   is recorded.
2. ``replayed``: the same controller, reset, stepped in a tight loop on the recorded
   measurements (the torques are compared with the simulator's: equal bit for bit, so the
   same QPs are solved); the median per solve. ``in_simulator - replayed`` is what the
   simulator around the controller costs it: the plant's compiled code and the rollout's
   Python between two solves evict the controller's data and code from the caches.
3. ``qp_only``: within the replay, the time of ``plan()`` alone (QP data, OSQP, reading the
   plan); ``replayed - qp_only`` is the Python of the step around the QP (observer, window,
   elevation key, friction model, limits, timing).
4. ``bench_design``: ``benchmarks/mpc.py``'s closed loop (its design: no encoder delay, no
   friction feed-forward, ``[controller.mpc]`` defaults) in this process, the figure the
   README quotes; ``qp_only - bench`` is the design's heavier QP (friction feed-forward,
   weights).

    python benchmarks/mpc_sim.py [--quick]
"""

from __future__ import annotations

import time

import numpy as np

import seadrive as sd
from _common import ROOT, entry, main_of, quiet_warnings


def _median_us(xs, skip: int = 100) -> float:
    a = np.asarray(xs, float)[skip:]
    return float(np.median(a) * 1e6)


def measure(seconds: float) -> dict:
    """The four medians (us per solve) and the counts behind them."""
    from seadrive.sim.simulator import Simulator

    design = sd.load_design(ROOT / "designs" / "tushev2015_mpc.toml")
    sim = Simulator(design, None)
    ctl = sim.controller
    seen, torques = [], []
    step = ctl.step

    def recording(m):
        seen.append(m)
        u = step(m)
        torques.append(np.array(u, copy=True))
        return u

    ctl.step = recording
    try:
        sim.run(duration_s=seconds)
    finally:
        del ctl.step  # the instance attribute: back to the class' method
    in_sim = list(ctl.stats.solve_s)
    in_sim_cpu = list(ctl.stats.solve_cpu_s)
    sim_torques = np.array(torques)

    plan_s: list[float] = []
    plan = ctl.plan

    def timed_plan(*a, **k):
        t0 = time.perf_counter()
        p = plan(*a, **k)
        plan_s.append(time.perf_counter() - t0)
        return p

    ctl.reset()
    ctl.plan = timed_plan
    try:
        replay_torques = np.array([ctl.step(m) for m in seen])
    finally:
        del ctl.plan
    replayed = list(ctl.stats.solve_s)
    return {
        "in_simulator_us": _median_us(in_sim), "in_simulator_cpu_us": _median_us(in_sim_cpu),
        "replayed_us": _median_us(replayed), "qp_only_us": _median_us(plan_s),
        "solves": len(in_sim), "replay_equal": bool(np.array_equal(sim_torques, replay_torques)),
    }


def bench_figure(steps: int) -> float:
    """``benchmarks/mpc.py``'s closed loop (N = 20, condensed), median per solve (us)."""
    import mpc as bm

    design = bm.bench_design()
    pv = bm.make_preview(design, steps * 2e-3 + 1.0, 2e-3)
    ctl = bm.make_mpc(design, pv, horizon=20, fallback=None, form="condensed")
    bm.linear_loop(ctl, pv, steps)
    return _median_us(ctl.stats.solve_s)


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    quiet_warnings()
    m = measure(12.0 if quick else 20.0)
    bench = bench_figure(1000 if quick else 4000)
    gaps = {"simulator_around_the_step_us": m["in_simulator_us"] - m["replayed_us"],
            "python_around_the_qp_us": m["replayed_us"] - m["qp_only_us"],
            "design_qp_over_bench_qp_us": m["qp_only_us"] - bench}
    det = {**m, "bench_closed_loop_us": bench, **gaps}
    same = "same process, same design (tushev2015_mpc), same measurements (replay bit-equal)"
    return [
        entry("mpc_in_simulator_median_us", "OSQP MPC per solve inside the simulator (tushev2015_mpc), median",
              m["in_simulator_us"], "us", target=("<=", 60.0), details=det),
        entry("mpc_replayed_median_us", "the same controller replayed on the recorded measurements, median per solve",
              m["replayed_us"], "us", details={"equal_to_the_simulator_s_torques": m["replay_equal"]}),
        entry("mpc_qp_only_median_us", "of which plan() (QP data, OSQP solve, plan read), median", m["qp_only_us"],
              "us"),
        entry("ratio_in_simulator_over_replayed", "in-simulator / replayed MPC step (the simulator's cost to it)",
              m["in_simulator_us"] / m["replayed_us"], "x", kind="ratio", equal_work=same,
              differs="the simulator's plant and rollout run between two solves"),
    ]


def main() -> None:
    main_of(run, __doc__, "a shorter run")


if __name__ == "__main__":
    main()
