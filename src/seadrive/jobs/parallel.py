"""The report's jobs side by side: each in a process forked from this one, at most ``slots`` busy.

A job starts when the jobs it comes after (:attr:`seadrive.jobs.registry.JobSpec.after`) have
finished and its processes fit in the free slots: a job with its own worker pool
(:attr:`~seadrive.jobs.registry.JobSpec.pool`) takes every slot (it runs alone), any other job
one. Among the jobs that may start, the longest by the preflight estimate
(:func:`seadrive.jobs.preflight.job_needs`) goes first. Every job process dies with this one
(:func:`seadrive.analysis.workers.die_with_parent`). The outcomes are handed back in the order
of ``todo`` (the table order), each as soon as it and every one before it have finished.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing as mp
import os
import pickle
import time
import traceback
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection, wait
from typing import Any

__all__ = [
    "Outcome",
    "run_side_by_side",
]

#: ``(key, kind, payload, stdout, seconds)``: kind ``"ok"`` (payload the job's result dict) or
#: ``"refused"`` (payload the :class:`DesignError` message)
Outcome = tuple[str, str, Any, str, float]


def _sendable(res: dict[str, Any]) -> dict[str, Any]:
    """The entries of a job's result that can be pickled back to the parent.

    The report reads only a job's ``files``, ``_stdout`` and ``_cached`` (all a cache hit
    has); live objects such as a synthesised design's state-space models stay in the job's process.
    """
    out = {}
    for k, v in res.items():
        try:
            pickle.dumps(v)
        except Exception:  # noqa: BLE001 (any object pickle refuses, whatever it raises)
            continue
        out[k] = v
    return out


def _child(conn: Connection, parent: int, key: str, run: Callable[[str], dict[str, Any]]) -> None:
    from ..analysis.workers import die_with_parent
    from ..config.errors import DesignError

    die_with_parent(parent)
    buf = io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(buf):
            res = run(key)
        msg: tuple = ("ok", _sendable(dict(res or {})), buf.getvalue(), time.perf_counter() - t0)
    except DesignError as exc:
        msg = ("refused", str(exc), buf.getvalue(), time.perf_counter() - t0)
    except BaseException as exc:  # a bug: raised again in the parent, its traceback kept
        msg = ("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", buf.getvalue(), 0.0)
    try:
        conn.send(msg)
    except Exception as exc:  # a result that cannot be pickled (a programming error)
        conn.send(("error", f"the result of {key} cannot be sent back: {exc!r}", msg[2], 0.0))
    conn.close()


def _start(ctx: Any, parent: int, key: str, run: Callable[[str], dict[str, Any]]) -> tuple[Any, Connection]:
    rx, tx = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(tx, parent, key, run), name=f"seadrive-job-{key}")
    proc.start()
    tx.close()
    return proc, rx


def run_side_by_side(
    todo: list[str], run: Callable[[str], dict[str, Any]], *, slots: int, pool_size: int,
    after: dict[str, tuple[str, ...]], pools: set[str], estimate: dict[str, float],
    tick: Callable[[], None] | None = None,
) -> Iterator[Outcome]:
    """Run ``run(key)`` for every key of ``todo`` in forked processes; yield the outcomes in ``todo`` order.

    Parameters
    ----------
    todo
        The job keys, in the order their outcomes are yielded.
    run
        ``run(key) -> result dict`` (called in the forked process; its printed output is captured).
    slots
        The most processes busy at a time (>= 1).
    pool_size
        The processes a job of ``pools`` runs (capped at ``slots``).
    after
        ``{key: keys it waits for}`` (keys not in ``todo`` are ignored).
    pools
        The keys that run worker pools of their own.
    estimate
        ``{key: estimated wall time (s)}``: the longest ready job starts first.
    tick
        Called about once a second while jobs run (a progress bar's redraw).

    Yields
    ------
    Outcome
        ``(key, "ok" | "refused", result or message, printed output, wall time in s)``.
    """
    if slots < 1:
        raise ValueError(f"run_side_by_side: slots must be >= 1, got {slots}")
    ctx = mp.get_context("fork")
    parent = os.getpid()
    planned = set(todo)
    waiting = list(todo)
    running: dict[str, tuple[Any, Connection, int]] = {}
    done: dict[str, Outcome] = {}
    finished: set[str] = set()
    n_out = 0
    try:
        while n_out < len(todo):
            busy = sum(w for _, _, w in running.values())
            ready = [k for k in waiting if all(d in finished or d not in planned for d in after.get(k, ()))]
            for k in sorted(ready, key=lambda k: -estimate.get(k, 0.0)):
                w = min(slots, pool_size) if k in pools else 1
                if busy + w <= slots or not running:
                    running[k] = (*_start(ctx, parent, k, run), w)
                    waiting.remove(k)
                    busy += w
            by_conn = {rx: k for k, (_, rx, _) in running.items()}
            for rx in wait(list(by_conn), timeout=1.0):
                k = by_conn[rx]
                proc, _, _ = running.pop(k)
                try:
                    kind, payload, out, dt = rx.recv()
                except EOFError:
                    proc.join()
                    raise RuntimeError(f"the process of job {k} ended (exit code {proc.exitcode}) "
                                       "without a result") from None
                rx.close()
                proc.join()
                if kind == "error":
                    raise RuntimeError(f"job {k} failed in its process: {payload}")
                done[k] = (k, kind, payload, out, dt)
                finished.add(k)
            if tick is not None:
                tick()
            while n_out < len(todo) and todo[n_out] in done:
                yield done.pop(todo[n_out])
                n_out += 1
    finally:
        for proc, rx, _ in running.values():  # an error or an interrupt: the rest stop with it
            proc.kill()
            proc.join()
            rx.close()
