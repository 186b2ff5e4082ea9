"""Fuzz the command line with malformed, hostile and edge-valid design files: never a traceback.

Hypothesis (``derandomize=True``: the same examples every run, so a failure in CI is a failure
on every machine) generates, per ``make test``, more than 1000 design files and runs
``seadrive`` in-process on each with ``--dry-run`` (every check of the real run, nothing
computed or written), one command per file. Hypothesis keeps no example database when it is
derandomized (it refuses ``database=`` with ``derandomize=True``), so the example database is
this test's own: the final (shrunk) example of any failure is written to
``tests/fuzz-corpus/<hash>.<command>.toml``, which is committed and replayed by
:func:`test_stored_examples` on every run before anything is generated.

- *key mutations* of ``designs/tushev2015.toml`` (delete, rename or retype keys and tables;
  zero, negative, NaN, infinite, huge and tiny values): each either passes every check (exit 0,
  nothing on stderr) or is refused with exactly one line on stderr that names the file and one
  of the mutated keys with its section;
- *broken TOML text*: refused with one line naming the file (or valid);
- *valid edges* (zero motions, zero friction, zero wind, rigid axes, one grid point, 500 Hz and
  10 kHz drives, numbers at the bounds of their keys): exit 0, always; a few of them also run
  ``disturbances`` and ``reference`` for real, whose results are finite;
- *out of range*: one number just outside its key's bounds: exit 2 naming that key;
- the *attacks* of the reliability specification (huge jobs, hostile files, garbage TLE/RAO).

Any other exception escapes ``main`` and fails the test (hypothesis shrinks it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import re
import time
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.control import current_build_context

from seadrive.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
BASE_TEXT = (ROOT / "designs" / "tushev2015.toml").read_text()
BASE = tomllib.loads(BASE_TEXT)
#: the example database: every failing example ever found, as the design file and the command
CORPUS = Path(__file__).resolve().parent / "fuzz-corpus"
#: generated design files per run, by generator (1 080 in all)
N_KEY, N_TEXT, N_EDGE, N_RANGE, N_REAL = 540, 160, 250, 110, 20


def _settings(n: int) -> settings:
    return settings(max_examples=n, deadline=None, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.filter_too_much])

# ------------------------------------------------------------------------- a small TOML writer
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _val(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def dumps(doc: dict[str, Any]) -> str:
    """TOML text of a dict (tables as [headers], dicts inside lists inline)."""
    lines: list[str] = []

    def table(d: dict[str, Any], path: list[str]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if path and (scalars or not subs):
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        for k, v in scalars.items():
            lines.append(f"{_key(k)} = {_val(v)}")
        for k, v in subs.items():
            table(v, [*path, k])

    table(doc, [])
    return "\n".join(lines) + "\n"


def test_writer_round_trips_the_base_design():
    assert tomllib.loads(dumps(BASE)) == BASE


# ------------------------------------------------------------------------- mutations
def _paths(d: dict[str, Any], pre: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for k, v in d.items():
        out.append((*pre, k))
        if isinstance(v, dict):
            out.extend(_paths(v, (*pre, k)))
    return out


PATHS = _paths(BASE)
BAD_VALUES = st.sampled_from(
    [0, 0.0, -1, -1.0, -1e-9, 1e308, -1e308, 1e-300, 2**63 - 1, -(2**63), 2**64, 10**400, float("nan"),
     float("inf"), float("-inf"), "", "ten", "10", True, False, [], [1.0], [1, "a"], {}, {"x": 1}, 0.5, 3,
     359.999, 1e6]
)


def _get_parent(doc: dict[str, Any], path: tuple[str, ...]) -> dict[str, Any]:
    d = doc
    for p in path[:-1]:
        d = d[p]
    return d


@st.composite
def key_mutation(draw) -> tuple[dict[str, Any], list[tuple[tuple[str, ...], str | None]]]:
    """A deep copy of the base design with 1-3 key mutations; returns (doc, [(path, new name of a rename)])."""
    doc = json.loads(json.dumps(BASE))
    muts: list[tuple[tuple[str, ...], str | None]] = []
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _get_parent(doc, path)
        op = draw(st.sampled_from(["delete", "rename", "value", "value", "value", "scale"]))
        new = None
        if op == "delete":
            del parent[path[-1]]
        elif op == "rename":
            new = draw(st.sampled_from([path[-1] + "_x", path[-1].upper(), path[-1][:-1] or "q", "tyop"]))
            parent[new] = parent.pop(path[-1])
        elif op == "value":
            parent[path[-1]] = draw(BAD_VALUES)
        else:  # scale a number by a factor that keeps its type
            v = parent[path[-1]]
            if isinstance(v, int | float) and not isinstance(v, bool):
                f = draw(st.sampled_from([-1, 0, 10, 1000, 1e-6]))
                parent[path[-1]] = v * f
            else:
                parent[path[-1]] = draw(BAD_VALUES)
        muts.append((path, new))
    return doc, muts


def names_a_mutated_key(msg: str, muts: list[tuple[tuple[str, ...], str | None]]) -> bool:
    """The refusal names one of the mutations: the key (or its new name) and the section it is in.

    ``[drive.azimuth] sample_rate_hz`` is named by ``sample_rate_hz`` with ``[drive``: a check
    between the two axes' keys names the other axis' key of the same name; a table by its
    header (``[mount``) or, at the top level, by ``(top level) name``."""
    for path, new in muts:
        key = path[-1]
        if len(path) == 1:
            if f"[{key}" in msg or f"(top level) {new or key}" in msg or (new and f"[{new}" in msg):
                return True
            continue
        if f"[{path[0]}" in msg and (key in msg or (new is not None and new in msg)):
            return True
    return False


@st.composite
def broken_text(draw) -> str:
    """The base text with a slice deleted, junk inserted or the end cut off."""
    text = BASE_TEXT
    n = len(text)
    op = draw(st.sampled_from(["cut", "delete", "insert"]))
    i = draw(st.integers(0, n - 1))
    if op == "cut":
        return text[:i]
    if op == "delete":
        j = draw(st.integers(i, min(n, i + 40)))
        return text[:i] + text[j:]
    junk = draw(st.text(alphabet="[]{}=\"',.#\n xyz0-+e\ufeff\x00", min_size=1, max_size=6))
    return text[:i] + junk + text[i:]


# ------------------------------------------------------------------------- running the commands
def _commands() -> list[str]:
    """The commands whose positional argument is a design file (identify reads logs)."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sorted(n for n, p in sub.choices.items() if any(a.dest == "design" and not a.option_strings for a in p._actions))


COMMANDS = _commands()


def run(argv: list[str]) -> tuple[int, str, float]:
    err, out = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse; a command must not exit by itself otherwise
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, err.getvalue(), time.perf_counter() - t0


@contextlib.contextmanager
def kept_on_failure(path: Path, cmd: str):
    """Write the design file to :data:`CORPUS` when the final (shrunk) example of a failure runs."""
    try:
        yield
    except BaseException:
        try:
            final = current_build_context().is_final
        except Exception:  # noqa: BLE001 (not inside a hypothesis test: a stored example failing again)
            final = False
        if final:
            text = path.read_text()
            CORPUS.mkdir(exist_ok=True)
            (CORPUS / f"{hashlib.sha256(text.encode()).hexdigest()[:16]}.{cmd}.toml").write_text(text)
        raise


def dry_run(cmd: str, path: Path, out: Path, other: Path) -> tuple[int, str]:
    """``seadrive cmd path --dry-run``: nothing may be written; returns (exit status, the one line or '')."""
    with kept_on_failure(path, cmd):
        return _dry_run(cmd, path, out, other)


def _dry_run(cmd: str, path: Path, out: Path, other: Path) -> tuple[int, str]:
    designs = [str(path), str(other)] if cmd == "compare" else [str(path)]
    rc, err, _ = run([cmd, *designs, "--out", str(out / cmd), "--dry-run", "--quiet"])
    assert not (out / cmd).exists(), f"seadrive {cmd} --dry-run created {out / cmd}"
    if rc == 0:
        assert err == "", (cmd, err)
        return 0, ""
    assert rc == 2, (cmd, rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, (cmd, err)
    msg = lines[0]
    assert msg.startswith("seadrive: error: "), (cmd, msg)
    assert "Traceback" not in msg and "numerical failure" not in msg, (cmd, msg)
    assert str(path) in msg, (cmd, msg)
    return 2, msg


@pytest.fixture(scope="module")
def other(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("fuzz") / "other.toml"
    p.write_text(re.sub(r'(?m)^name = "tushev2015"', 'name = "other"', BASE_TEXT))
    return p


def _stored() -> list[Path]:
    return sorted(CORPUS.glob("*.toml")) if CORPUS.is_dir() else []


@pytest.mark.parametrize("stored", _stored(), ids=lambda p: p.name)
def test_stored_examples(tmp_path, other, stored):
    """Every example that once failed: one line or a pass, no traceback, nothing written."""
    cmd = stored.name.split(".")[1]
    path = tmp_path / "stored.toml"
    path.write_text(stored.read_text())
    dry_run(cmd, path, tmp_path, other)


@_settings(N_KEY)
@given(key_mutation(), st.sampled_from(COMMANDS))
def test_malformed_designs_never_traceback(tmp_path, other, mut, cmd):
    doc, muts = mut
    path = tmp_path / "mutant.toml"
    path.write_text(dumps(doc))
    rc, msg = dry_run(cmd, path, tmp_path, other)
    if rc == 2:
        assert names_a_mutated_key(msg, muts), (cmd, muts, msg)


@_settings(N_TEXT)
@given(broken_text(), st.sampled_from(COMMANDS))
def test_broken_toml_never_traceback(tmp_path, other, text, cmd):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    dry_run(cmd, path, tmp_path, other)


# ------------------------------------------------------------------------- valid edges
def _schema_numbers(cls: type, pre: tuple[str, ...] = ()) -> dict[tuple[str, ...], tuple[type, dict]]:
    """Every number key of the schema below ``cls``: ``{path: (float or int, bounds)}``."""
    from seadrive.config.loader import _hints

    out = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.name == "source":
            continue
        tp = _hints(cls)[f.name]
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = args[0] if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 1 else tp
        if dataclasses.is_dataclass(inner):
            out.update(_schema_numbers(inner, (*pre, f.name)))
        elif inner in (float, int):
            out[(*pre, f.name)] = (inner, {k: f.metadata.get(k) for k in ("gt", "ge", "lt", "le")})
    return out


def _numbers() -> dict[tuple[str, ...], tuple[type, dict]]:
    from seadrive.config.schema import Design

    return _schema_numbers(Design)


NUMBERS = _numbers()
#: keys whose admissible values depend on other keys (checked between keys, or sizing the job):
#: they are set at their bounds by the named edges below, not one by one
COUPLED = {
    ("loads", ax, k) for ax in ("azimuth", "elevation") for k in ("dry_friction_nm", "static_friction_nm")
} | {
    ("drive", ax, k) for ax in ("azimuth", "elevation")
    for k in ("sample_rate_hz", "delay_s", "current_max_a", "torque_max_nm", "torque_constant_nm_a")
} | {("simulation", k) for k in ("duration_s", "settle_s", "substeps", "workers")}
EDGE_KEYS = sorted(
    p for p in NUMBERS
    if p[0] in ("mount", "ship", "loads", "drive", "ins") and p not in COUPLED and "tube" not in p
)


def _at_bound(tp: type, b: dict, high: bool) -> float | int:
    """A value at a key's bound (inclusive bounds exactly, strict ones just inside); unbounded: +-1e6."""
    if high:
        v = b["le"] if b["le"] is not None else (b["lt"] - abs(b["lt"]) * 1e-9 - 1e-12 if b["lt"] is not None else 1e6)
    else:
        v = b["ge"] if b["ge"] is not None else (b["gt"] + max(abs(b["gt"]) * 1e-9, 1e-9) if b["gt"] is not None else -1e6)
    return int(math.ceil(v) if not high else math.floor(v)) if tp is int else float(v)


def _set(doc: dict[str, Any], path: tuple[str, ...], v: Any) -> None:
    d = doc
    for p in path[:-1]:
        d = d.setdefault(p, {})
    d[path[-1]] = v


def _small() -> dict[str, Any]:
    """The base design on a 2 x 2 study grid of 2 s and a 2 s closed loop (cheap to run for real)."""
    doc = json.loads(json.dumps(BASE))
    doc["study"].update(az_deg={"start": 0, "stop": 90, "step": 90}, el_deg={"start": 0, "stop": 60, "step": 60},
                        duration_s=2.0, dt_s=0.01)
    doc["simulation"] = {"duration_s": 2.0, "settle_s": 0.5}
    return doc


def _edge_zero_motions(doc, draw):
    for m in draw(st.sets(st.sampled_from(["roll", "pitch", "yaw", "heave", "surge", "sway"]), min_size=1)):
        doc["ship"][m]["amplitude_" + ("deg" if m in ("roll", "pitch", "yaw") else "m")] = 0.0


def _edge_zero_friction(doc, draw):
    for ax in draw(st.sets(st.sampled_from(["azimuth", "elevation"]), min_size=1)):
        doc["loads"][ax].update(dry_friction_nm=0.0, static_friction_nm=0.0, viscous_nm_s_rad=0.0)


def _edge_zero_wind(doc, draw):
    for ax in draw(st.sets(st.sampled_from(["azimuth", "elevation"]), min_size=1)):
        doc["loads"][ax]["wind_amplitude_nm"] = 0.0


def _edge_zero_imbalance(doc, draw):
    doc["loads"]["elevation"]["imbalance_nm"] = 0.0


def _edge_rigid(doc, draw):
    for ax in draw(st.sets(st.sampled_from(["azimuth", "elevation"]), min_size=1)):
        doc["drive"][ax]["mechanics"] = "rigid"


def _edge_one_point(doc, draw):
    a, e = draw(st.sampled_from([(0, 0), (45, 30), (90, 75), (359, 89)]))
    doc["study"].update(az_deg={"start": a, "stop": a, "step": 1}, el_deg={"start": e, "stop": e, "step": 1})


def _edge_rate(doc, draw):
    fs = draw(st.sampled_from([500.0, 10000.0]))
    for ax in ("azimuth", "elevation"):  # one clock; the delay a whole number of periods; the MPC at 500 Hz divides it
        doc["drive"][ax].update(sample_rate_hz=fs, delay_s=draw(st.sampled_from([0.0, 1.0 / fs, 4.0 / fs])))


def _edge_friction_bounds(doc, draw):
    v = draw(st.sampled_from([0.0, 1e7]))
    for ax in ("azimuth", "elevation"):
        doc["loads"][ax].update(dry_friction_nm=v, static_friction_nm=v)


def _edge_torque_bounds(doc, draw):
    t, kt = draw(st.sampled_from([(1e-6, 1e-6), (1e7, 1e5), (1e-6, 1e5)]))
    for ax in ("azimuth", "elevation"):
        doc["drive"][ax].update(torque_max_nm=t, torque_constant_nm_a=kt)
        doc["drive"][ax].pop("current_max_a", None)


def _edge_number(doc, draw):
    path = draw(st.sampled_from(EDGE_KEYS))
    tp, b = NUMBERS[path]
    _set(doc, path, _at_bound(tp, b, draw(st.booleans())))


EDGES = [_edge_zero_motions, _edge_zero_friction, _edge_zero_wind, _edge_zero_imbalance, _edge_rigid, _edge_one_point,
         _edge_rate, _edge_friction_bounds, _edge_torque_bounds, _edge_number, _edge_number, _edge_number]


@st.composite
def valid_edge(draw) -> dict[str, Any]:
    """The small base design with 1-4 edges, each valid on its own and together."""
    doc = _small()
    for edge in draw(st.lists(st.sampled_from(EDGES), min_size=1, max_size=4)):
        edge(doc, draw)
    return doc


@_settings(N_EDGE)
@given(valid_edge(), st.sampled_from(COMMANDS))
def test_valid_edges_pass_every_check(tmp_path, other, doc, cmd):
    path = tmp_path / "edge.toml"
    path.write_text(dumps(doc))
    rc, msg = dry_run(cmd, path, tmp_path, other)
    assert rc == 0, msg


@_settings(N_REAL)
@given(valid_edge())
def test_valid_edges_compute_finite_results(tmp_path, doc):
    """What ``disturbances``, ``reference`` and ``models`` compute (all but the figures) on valid edges:
    finite torques, ``max |M| >= mean |M| >= 0``, a demand at least the wind bound, finite models, and the
    printed summaries (which once divided by a zero friction or a zero yaw torque)."""
    from seadrive.analysis.study import disturbance_study
    from seadrive.config.loader import load_design
    from seadrive.jobs.finite import non_finite_numbers
    from seadrive.jobs.reference import demand_summary
    from seadrive.plant.linear import models_document
    from seadrive.reference.demand import reference_demand
    from seadrive.world.sea import ship_motion

    path = tmp_path / "edge.toml"
    path.write_text(dumps(doc))
    d = load_design(path)
    motion = ship_motion(d)
    res = disturbance_study(d, motion)
    for mx, mean in ((res.az_const_max, res.az_const_mean), (res.az_var_max, res.az_var_mean), (res.el_max, res.el_mean)):
        assert np.all(np.isfinite(mx)) and np.all(mean >= 0)
        assert np.all(mx >= mean - 1e-9 * np.maximum(1.0, mx))  # the max of |M| bounds its time mean
    dem = reference_demand(d, motion)
    for a in (dem.az_rate, dem.az_accel, dem.az_torque, dem.el_rate, dem.el_accel, dem.el_torque):
        assert np.all(np.isfinite(a))
    assert np.all(dem.az_torque >= d.loads.azimuth.wind_amplitude_nm * (1 - 1e-12))
    assert len(demand_summary(d, dem)) >= 4
    assert not list(non_finite_numbers(models_document(d)))


# ------------------------------------------------------------------------- out of range
RANGE_KEYS = sorted(p for p, (_, b) in NUMBERS.items() if p[0] in ("mount", "ship", "loads", "drive", "ins", "simulation")
                    and "tube" not in p and any(v is not None for v in b.values()))


@st.composite
def out_of_range(draw) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The small base design with one number just outside its key's bounds."""
    doc = _small()
    path = draw(st.sampled_from(RANGE_KEYS))
    tp, b = NUMBERS[path]
    sides = [s for s, ks in (("low", ("gt", "ge")), ("high", ("lt", "le"))) if any(b[k] is not None for k in ks)]
    side = draw(st.sampled_from(sides))
    if side == "low":
        lim = b["ge"] if b["ge"] is not None else b["gt"]
        v = lim - max(abs(lim) * 1e-3, 1e-6) if b["ge"] is not None else lim
    else:
        lim = b["le"] if b["le"] is not None else b["lt"]
        v = lim + max(abs(lim) * 1e-3, 1e-6) if b["le"] is not None else lim
    _set(doc, path, (math.floor(v) if side == "low" else math.ceil(v)) if tp is int else float(v))
    return doc, path


@_settings(N_RANGE)
@given(out_of_range(), st.sampled_from(COMMANDS))
def test_out_of_range_numbers_are_refused_naming_the_key(tmp_path, other, case, cmd):
    doc, path = case
    f = tmp_path / "range.toml"
    f.write_text(dumps(doc))
    rc, msg = dry_run(cmd, f, tmp_path, other)
    assert rc == 2, (path, cmd)
    assert f"[{'.'.join(path[:-1])}] {path[-1]} = " in msg and "expected" in msg, (path, msg)


# ------------------------------------------------------------------------- the specification's attacks
ATTACKS = [  # (TOML appended to a design extending tushev2015, command, what the one line must say)
    ("[simulation]\nduration_s = 1e6\n", "simulate", "[simulation] duration_s"),
    ('[target]\nkind = "fixed"\naz_deg = 1.0\nel_deg = 30.0\nduration_s = 1e9\n', "reference", "[target] duration_s"),
    ("[drive.azimuth]\nsample_rate_hz = 1e9\n", "simulate", "[drive.azimuth] sample_rate_hz"),
    ("[drive.azimuth]\nsample_rate_hz = 1e308\n[drive.elevation]\nsample_rate_hz = 1e308\n", "models",
     "sample_rate_hz"),
    ("[drive.elevation]\ndelay_s = 1e6\n", "simulate", "[drive.elevation] delay_s"),
    ("[study]\naz_deg = { start = 0, stop = 360, step = 1e-5 }\nel_deg = { start = 0, stop = 90, step = 1e-3 }\n",
     "disturbances", "[study] az_deg / el_deg"),
    ("[sweep]\nseeds = 1000000000000\n", "sweep", "[sweep] seeds"),
    ("[loads.azimuth]\nwind_seed = " + "7" * 400 + "\n", "disturbances", "[loads.azimuth] wind_seed"),
    ("[drive.azimuth]\nstiffness_nm_rad = 1e308\n", "design", "[drive.azimuth] stiffness_nm_rad"),
    ("[mount.elevation]\ninertia = 1e-300\n", "models", "[mount.elevation] inertia"),
    ("[loads.elevation]\nwind_amplitude_nm = 1e308\n", "simulate", "[loads.elevation] wind_amplitude_nm"),
    ('[controller]\ndefault = ""\n', "simulate", "[controller]: default = ''"),
    ("[controller.mpc]\nrate_hz = 300.0\n", "report", "[controller.mpc] rate_hz = 300"),
    ("[drive.elevation]\nsample_rate_hz = 1000.0\n", "simulate", "[drive.elevation] sample_rate_hz"),
    ("[loads.azimuth]\ndry_friction_nm = 100.0\n", "disturbances", "inherited from the base file"),
    ('[sea]\nkind = "jonswap"\nsea_state = 6\nrao_csv = "/dev/zero"\n', "disturbances", "character device"),
    ('[target]\nkind = "satellite"\ntle_file = "/dev/zero"\nutc = "2020-01-02T08:25:00Z"\n', "reference",
     "[target] tle_file"),
]


@pytest.mark.parametrize(("body", "cmd", "needle"), ATTACKS, ids=[f"{c}-{i}" for i, (_, c, _) in enumerate(ATTACKS)])
def test_the_specifications_attacks_are_one_line(tmp_path, other, body, cmd, needle):
    f = tmp_path / "attack.toml"
    f.write_text(f'[design]\nbase = "{ROOT / "designs" / "tushev2015.toml"}"\nname = "attack"\n{body}')
    rc, msg = dry_run(cmd, f, tmp_path, other)
    assert rc == 2 and needle in msg, msg


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda d: d["mount"]["azimuth"].update(inertia_el0=-5.0), "[mount.azimuth] inertia_el0 = -5.0: expected"),
        (lambda d: d["ship"]["roll"].update(period_s=0.0), "[ship.roll] period_s = 0.0: expected"),
        (lambda d: d["ship"]["roll"].update(periodd_s=12.0), "[ship.roll] periodd_s: unknown key"),
        (lambda d: d["study"].update(duration_s="60"), "[study] duration_s = '60': expected a number"),
        (lambda d: d["study"].update(dt_s=float("nan")), "[study] dt_s = nan: expected a finite number"),
        (lambda d: d.pop("mount"), "(top level) mount: missing required table [mount]"),
    ],
)
def test_one_line_names_file_key_and_expectation(tmp_path, edit, expect):
    doc = json.loads(json.dumps(BASE))
    edit(doc)
    path = tmp_path / "bad.toml"
    path.write_text(dumps(doc))
    for cmd in ("disturbances", "report"):
        rc, err, _ = run([cmd, str(path), "--out", str(tmp_path / "o"), "--quiet"])
        assert rc == 2
        line = err.strip()
        assert "\n" not in line and line.startswith(f"seadrive: error: {path}: ") and expect in line, line
        assert not (tmp_path / "o").exists()


def test_missing_file_and_bad_out_folder(tmp_path):
    rc, err, _ = run(["disturbances", str(tmp_path / "nope.toml")])
    assert rc == 2 and "no such design file" in err and err.count("\n") == 1
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    rc, err, _ = run(["disturbances", str(ROOT / "designs" / "tushev2015.toml"), "--out", str(blocker / "sub")])
    assert rc == 2 and err.count("\n") == 1 and f"{blocker}: a file, not a folder" in err


# ------------------------------------------------------------------------- help and progress
_UNIT_HINT = re.compile(r"\((?:[^)]*\b(?:s|deg|rad|Hz|N·m|N\*m|arcsec|m|kg|%|dB|samples|bits|processes)\b[^)]*)\)|_(?:s|deg|hz|nm|arcsec|m)\b")


def test_every_option_is_explained_with_units():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, p in sub.choices.items():
        assert p.description and len(p.description) > 20, name
        for a in p._actions:
            if a.dest == "help":
                continue
            assert a.help and len(a.help) >= 10, (name, a.dest)
            if a.type in (int, float):  # a number: its unit must be said
                assert _UNIT_HINT.search(a.help) or _UNIT_HINT.search(a.dest), (name, a.dest, a.help)


def test_progress_is_silent_off_a_terminal(monkeypatch):
    import io as _io

    from seadrive.io import console as cli

    class Tty(_io.StringIO):
        def isatty(self):
            return True

    err = Tty()
    monkeypatch.setattr("sys.stderr", err)
    monkeypatch.setattr("sys.stdout", Tty())
    for _ in cli.progress(range(3), quiet=False, desc="on a terminal"):
        pass
    assert "on a terminal" in err.getvalue()
    for quiet, stdout in ((True, Tty()), (False, _io.StringIO())):  # --quiet, or stdout piped
        err = Tty()
        monkeypatch.setattr("sys.stderr", err)
        monkeypatch.setattr("sys.stdout", stdout)
        for _ in cli.progress(range(3), quiet=quiet, desc="hidden"):
            pass
        assert err.getvalue() == ""


def _weak_drive_text(torque_nm: float) -> str:
    """The base design with an azimuth drive of ``torque_nm`` (a drive too weak for any target)."""
    doc = json.loads(json.dumps(BASE))
    doc["drive"]["azimuth"]["torque_max_nm"] = torque_nm
    doc["drive"]["azimuth"].pop("current_max_a", None)
    doc["study"].update(az_deg={"start": 0, "stop": 90, "step": 90}, el_deg={"start": 0, "stop": 75, "step": 75},
                        duration_s=5.0)
    return dumps(doc)


def test_reference_with_a_drive_too_weak_for_every_target(tmp_path):
    """5 N m of azimuth torque: the demand includes the 60 N m wind bound at every point, so no point is
    trackable; the design passes every check (it is a valid design of a weak drive) and the reference
    says so rather than refusing it."""
    from seadrive.config.loader import load_design
    from seadrive.reference.demand import reference_demand
    from seadrive.world.sea import ship_motion

    path = tmp_path / "weak.toml"
    path.write_text(_weak_drive_text(5.0))
    rc, err, _ = run(["reference", str(path), "--out", str(tmp_path / "o"), "--dry-run", "--quiet"])
    assert rc == 0 and err == "", err
    d = load_design(path)
    dem = reference_demand(d, ship_motion(d))  # what the command computes, without its figures
    assert np.all(dem.az_torque >= BASE["loads"]["azimuth"]["wind_amplitude_nm"]) and np.all(dem.az_torque > 5.0)
    assert not dem.trackable.any()
    assert dem.highest_el_deg == [None, None]
    assert dem.to_dict()["trackable"] == [[False, False], [False, False]]
