"""The mutation list (``tests/mutations.toml``) is well-formed and cannot rot silently.

``benchmarks/mutations.py`` (``make mutations``) applies each mutation to a copy of the
repository and requires its tests to fail. Here, fast, on the current source: every original
snippet still occurs exactly once in its file, the mutated file still parses (a mutation that
is a syntax error would "kill" by an import error, proving nothing), the mutation is a change
of the package's source (not of a test; the one exception: tests/conftest.py's hook that says
a skipped browser test loudly, which is what its test checks), and every named test exists.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _runner():
    spec = importlib.util.spec_from_file_location("seadrive_mutations", ROOT / "benchmarks" / "mutations.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


RUNNER = _runner()
MUTATIONS = RUNNER.load(ROOT / "tests" / "mutations.toml")


def test_there_is_a_mutation_for_every_rewritten_test():
    guarded = {t.split("::")[0] for m in MUTATIONS for t in m["tests"]}
    assert guarded >= {f"tests/test_{n}.py" for n in (
        "report", "simulate", "sweep", "cli_fuzz", "targets", "kinematics", "disturbances", "notebooks", "golden",
        "resultcache")}


@pytest.mark.parametrize("m", MUTATIONS, ids=[m["id"] for m in MUTATIONS])
def test_mutation_applies_once_and_parses(m):
    path = ROOT / m["file"]
    # the package's source; the one exception is the suite's own hook that says a skip loudly
    assert (m["file"].startswith("src/seadrive/") or m["file"] == "tests/conftest.py") and path.is_file(), m["file"]
    text = path.read_text()
    assert text.count(m["original"]) == 1, f"{m['id']}: the original snippet occurs {text.count(m['original'])} times"
    mutated = text.replace(m["original"], m["replacement"])
    assert mutated != text
    ast.parse(mutated, filename=m["file"])  # a syntax error would be a kill that proves nothing


@pytest.mark.parametrize("m", MUTATIONS, ids=[m["id"] for m in MUTATIONS])
def test_named_tests_exist(m):
    for node in m["tests"]:
        file, _, name = node.partition("::")
        func = name.split("[")[0]
        tree = ast.parse((ROOT / file).read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert func in names, f"{m['id']}: {node} is not a test in {file}"


def test_the_runner_sees_a_killed_and_a_survived_run():
    """The verdict: every named test among the failures is a kill; a pass is a survival; a
    collection error (exit status 2) or a failure of another test is no kill."""
    tests = ["tests/test_a.py::test_x", "tests/test_a.py::test_p"]
    v = RUNNER.verdict
    assert v(tests, {"returncode": 1, "failed": ["tests/test_a.py::test_x", "tests/test_a.py::test_p[1]"]}) == "killed"
    assert v(tests, {"returncode": 1, "failed": ["tests/test_a.py::test_x"]}) == "partly"
    assert v(tests, {"returncode": 1, "failed": ["tests/test_a.py::test_other"]}) == "error"
    assert v(tests, {"returncode": 0, "failed": []}) == "survived"
    assert v(tests, {"returncode": 2, "failed": []}) == "error"
    assert v(tests, {"returncode": None, "failed": []}) == "timeout"
