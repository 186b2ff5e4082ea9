"""The report's jobs side by side (``--workers N``) give what one after the other gives.

Truths checked: on a cheap subset of tushev2015 the JSON files and the printed summaries of
``--workers 2`` are byte for byte those of ``--workers 1``; the scheduler never has more
processes busy than its slots, starts a job only after the jobs it comes after, runs a pooled
job alone, hands the outcomes back in the table order, and lists a refusal without stopping
the others.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from seadrive.cli import main
from seadrive.config.errors import DesignError
from seadrive.jobs.parallel import run_side_by_side
from seadrive.jobs.registry import JOBS
from test_report import small_design


def test_side_by_side_gives_the_sequential_json_and_summaries(tmp_path, capsys, monkeypatch):
    design = small_design(tmp_path)
    logs, folders = {}, {}
    for w in (1, 2):
        monkeypatch.setenv("SEADRIVE_CACHE", str(tmp_path / f"cache{w}"))  # both compute (an empty cache)
        folders[w] = tmp_path / f"out{w}"
        capsys.readouterr()
        assert main(["report", str(design), "--out", str(folders[w]), "--workers", str(w),
                     "--only", "disturbances,models,reference"]) == 0
        lines = capsys.readouterr().out.replace(str(folders[w]), "OUT").splitlines()
        logs[w] = [ln for ln in lines if not ln.startswith("wrote OUT/report.html")]  # its wall time differs
    assert logs[1] == logs[2] and any("disturbances.json" in ln for ln in logs[1])
    names = sorted(p.name for p in folders[1].glob("*.json"))
    assert names == sorted(p.name for p in folders[2].glob("*.json"))
    assert {"disturbances.json", "models.json", "reference.json"} <= set(names)
    for n in names:
        assert (folders[1] / n).read_bytes() == (folders[2] / n).read_bytes(), n


def _fake(folder: Path, seconds: dict[str, float], refuse: str = ""):
    def run(key: str) -> dict:
        t0 = time.time()
        print(f"job {key} says hello")
        if key == refuse:
            raise DesignError(f"{key} refuses")
        seen = sorted(p.stem for p in folder.glob("*.done"))
        time.sleep(seconds[key])
        (folder / f"{key}.done").write_text(json.dumps({"start": t0, "end": time.time(), "seen": seen}))
        return {"files": [str(folder / f"{key}.done")]}
    return run


def test_scheduler_respects_slots_dependencies_pools_and_order(tmp_path):
    todo = ["a", "b", "c", "p", "d"]
    seconds = {"a": 0.6, "b": 0.1, "c": 0.1, "p": 0.2, "d": 0.1}
    after = {"d": ("a",), "p": ("b",)}
    out = list(run_side_by_side(todo, _fake(tmp_path, seconds, refuse="c"), slots=2, pool_size=2, after=after,
                                pools={"p"}, estimate={"a": 5.0}))
    assert [o[0] for o in out] == todo  # the table order, though b ends before a
    kinds = {k: kind for k, kind, *_ in out}
    assert kinds == {"a": "ok", "b": "ok", "c": "refused", "p": "ok", "d": "ok"}
    assert out[2][2] == "c refuses" and out[1][3] == "job b says hello\n"
    spans = {k: json.loads((tmp_path / f"{k}.done").read_text()) for k in todo if k != "c"}
    assert "a" in spans["d"]["seen"] and "b" in spans["p"]["seen"]  # each started after what it needs
    for k, s in spans.items():  # the pooled job ran alone; never more than two at a time
        overlap = [j for j, t in spans.items() if j != k and t["start"] < s["end"] and s["start"] < t["end"]]
        assert (not overlap) if k == "p" else len(overlap) <= 1, (k, overlap)
    assert spans["a"]["start"] < spans["b"]["start"] + 0.3  # a and b side by side: the longest first


def test_one_slot_runs_one_job_at_a_time(tmp_path):
    todo = ["a", "b", "c"]
    out = list(run_side_by_side(todo, _fake(tmp_path, dict.fromkeys(todo, 0.1)), slots=1, pool_size=1,
                                after={}, pools=set(), estimate={}))
    assert [o[1] for o in out] == ["ok"] * 3
    spans = sorted((json.loads((tmp_path / f"{k}.done").read_text()) for k in todo), key=lambda s: s["start"])
    assert all(x["end"] <= y["start"] for x, y in zip(spans, spans[1:], strict=False))


def test_a_job_that_dies_is_an_error_not_a_hang(tmp_path):
    import os

    def run(key: str) -> dict:
        os._exit(3)

    with pytest.raises(RuntimeError, match="exit code 3"):
        list(run_side_by_side(["x"], run, slots=2, pool_size=1, after={}, pools=set(), estimate={}))


def test_the_job_table_names_real_jobs_in_after():
    for spec in JOBS.values():
        assert all(dep in JOBS and dep != spec.key for dep in spec.after), spec.key


def test_negative_workers_refused(tmp_path, capsys):
    design = small_design(tmp_path)
    assert main(["report", str(design), "--out", str(tmp_path / "o"), "--workers", "-1", "--only", "models"]) == 2
    assert "--workers -1" in capsys.readouterr().err
