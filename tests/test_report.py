"""The design-review report: built from a small study, opened in headless Chromium.

Truths checked: the page loads from disk with no console error and no network request,
every embedded image decodes, the expected sections and tables are present; the Table III
numbers it prints are the analytic ones (J*A*w^2 for a single harmonic) and those of
disturbances.json; every design parameter is listed with its unit and its TOML comment.
"""

from __future__ import annotations

import base64
import fcntl
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from html.parser import HTMLParser
from pathlib import Path

import pytest

from seadrive.cli import main
from seadrive.config.loader import describe, load_design
from seadrive.report.parameters import toml_comments

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SCREENSHOT_DIR = ROOT / "results" / "test_report"


def set_key(text: str, table: str, key: str, value: str, comment: str = "") -> str:
    """Set ``key = value`` in ``[table]`` of a TOML text, keeping every comment (add the table if absent)."""
    line = f"{key} = {value}" + (f"  # {comment}" if comment else "")
    m = re.search(rf"(?m)^\[{re.escape(table)}\]\s*$", text)
    if m is None:
        return text.rstrip("\n") + f"\n\n[{table}]\n{line}\n"
    nxt = re.search(r"(?m)^\[", text[m.end():])
    end = m.end() + (nxt.start() if nxt else len(text) - m.end())
    body = text[m.end():end]
    if re.search(rf"(?m)^{re.escape(key)}\s*=", body):
        body = re.sub(rf"(?m)^{re.escape(key)}\s*=.*$", line, body, count=1)
    else:
        body = "\n" + line + body
    return text[:m.end()] + body + text[end:]


def small_design(tmp_path: Path, name: str = "small") -> Path:
    """designs/tushev2015.toml with a 3 x 3 study grid of 15 s and 6 s closed-loop runs (comments kept)."""
    text = (ROOT / "designs" / "tushev2015.toml").read_text()
    text = set_key(text, "study", "az_deg", "{ start = 0, stop = 90, step = 45 }", "small grid for the test")
    text = set_key(text, "study", "el_deg", "{ start = 0, stop = 75, step = 37.5 }")
    text = set_key(text, "study", "duration_s", "15.0")
    text = set_key(text, "simulation", "duration_s", "6.0")
    text = set_key(text, "simulation", "settle_s", "1.0")
    text = set_key(text, "design", "name", f'"{name}"')
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """The small report, built once per test session even with pytest-xdist workers (file lock)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        tmp = tmp_path_factory.mktemp("report")
        design = small_design(tmp)
        assert main(["report", str(design), "--out", str(tmp / "out"), "--quiet"]) == 0
        return design, tmp / "out"
    root = tmp_path_factory.getbasetemp().parent  # this session's folder, shared by its workers
    tmp = root / "report_shared"
    with open(root / "report_shared.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (tmp / "out" / "report.html").exists():
                tmp.mkdir(exist_ok=True)
                design = small_design(tmp)
                assert main(["report", str(design), "--out", str(tmp / "out"), "--quiet", "--force"]) == 0
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return tmp / "small.toml", tmp / "out"


# ---------------------------------------------------------------------------- HTML parsing
class _Tables(HTMLParser):
    """Collect tables (caption + rows of cell texts), section ids and image sources."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[dict] = []
        self.sections: list[str] = []
        self.images: list[str] = []
        self.scripts = 0
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._cap: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.sections.append(a.get("id", ""))
        elif tag == "img":
            self.images.append(a.get("src", ""))
        elif tag in ("script", "link", "iframe"):
            self.scripts += 1
        elif tag == "table":
            self.tables.append({"caption": "", "rows": []})
        elif tag == "caption":
            self._cap = []
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "caption" and self._cap is not None:
            self.tables[-1]["caption"] = "".join(self._cap).strip()
            self._cap = None
        elif tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1]["rows"].append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        elif self._cap is not None:
            self._cap.append(data)


def parse(out: Path) -> _Tables:
    p = _Tables()
    p.feed((out / "report.html").read_text(encoding="utf-8"))
    return p


def table(doc: _Tables, caption_part: str) -> list[list[str]]:
    hits = [t for t in doc.tables if caption_part in t["caption"]]
    assert hits, f"no table captioned {caption_part!r}: {[t['caption'] for t in doc.tables]}"
    return hits[0]["rows"]


# ---------------------------------------------------------------------------- content
def test_report_is_self_contained(built):
    _, out = built
    doc = parse(out)
    assert doc.scripts == 0
    assert doc.images and all(s.startswith("data:image/png;base64,") for s in doc.images)
    for s in doc.images:  # each is a real PNG
        assert base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    html_text = (out / "report.html").read_text()
    assert "http://" not in html_text and "https://" not in html_text
    assert {"design", "disturbances"} <= set(doc.sections)
    assert (out / "disturbances.json").exists()


def test_table_iii_numbers_are_the_analytic_and_json_ones(built):
    design_path, out = built
    d = load_design(design_path)
    rows = {r[0]: r for r in table(parse(out), "Table III")}
    # single harmonic: max |M| = J * A * w^2 (yaw 5 deg, 15 s, J_az0 = 1600)
    y = d.ship.yaw
    expect = d.mount.azimuth.inertia_el0 * y.amplitude * (2 * math.pi / y.period_s) ** 2
    got = float(rows["AZ, constant J_az: max |M| (N·m)"][2])
    assert got == pytest.approx(expect, abs=0.006)
    assert rows["AZ, constant J_az: max |M| (N·m)"][1] == "24.5"  # the paper's value, this is its ship
    js = json.loads((out / "disturbances.json").read_text())
    el_max = max(max(r) for r in js["elevation"]["max_nm"])
    assert float(rows["EL: max |M| (N·m)"][2]) == pytest.approx(el_max, abs=0.006)
    # variable J at the top of the grid (EL 75): J_az(75)/J_az0 times the constant-J value
    c2 = math.cos(math.radians(75)) ** 2
    j75 = d.mount.azimuth.inertia_el0 * c2 + d.mount.azimuth.j90 * (1 - c2)
    top = rows["AZ, variable J_az(el): max |M| at the highest EL (N·m)"]
    assert float(top[2]) == pytest.approx(expect * j75 / d.mount.azimuth.inertia_el0, abs=0.006)


def test_every_parameter_listed_with_unit_and_source(built):
    design_path, out = built
    rows = table(parse(out), "Every parameter")
    by_key = {r[0]: r for r in rows if len(r) == 5}
    for key, _value, unit, _doc in describe(load_design(design_path)):
        assert key in by_key, key
        assert by_key[key][2] == (unit or "—")
    assert by_key["mount.azimuth.inertia_el0"][1] == "1600"
    assert "Table II" in by_key["mount.azimuth.inertia_el0"][4]
    assert "LOST in the extraction" in by_key["mount.azimuth.inertia_el90"][4]  # the comment block above the key
    assert by_key["study.az_deg.step"][1] == "45" and "small grid" in by_key["study.az_deg.step"][4]
    assert by_key["ship.heading_deg"][4] == "default"


def expected_sections(design_path: Path) -> set[str]:
    """Sections whose first job exists in seadrive.cli and applies to the design."""
    from seadrive.jobs.registry import planned_jobs
    from seadrive.report.context import SECTIONS

    todo = set(planned_jobs(load_design(design_path))[0])
    return {s.key for s in SECTIONS if not s.jobs or s.jobs[0] in todo}


def test_every_available_section_is_there(built):
    design_path, out = built
    expect = expected_sections(design_path)
    assert {"design", "disturbances"} <= expect
    assert expect <= set(parse(out).sections)


def test_closed_loop_and_reference_tables_equal_their_json(built):
    """The small design runs simulate, reference and design: the report's tables carry the
    numbers of their JSON files (each file must be there: a missing one fails)."""
    _, out = built
    doc = parse(out)
    sim = json.loads((out / "simulate.json").read_text())["pointing_error_arcsec"]
    rows = {r[0]: r for r in table(doc, "Pointing error of the closed loop")}
    los = rows["drive line of sight (los)"]
    assert float(los[1]) == pytest.approx(sim["los"]["rms"], rel=1e-3)
    assert float(los[3]) == pytest.approx(sim["los"]["max"], rel=1e-3)
    lim = json.loads((out / "reference_limits.json").read_text())
    rows = table(doc, "Trackable region")[1:]
    got = [float(r[1]) for r in rows]
    assert len(got) == len(lim["highest_trackable_el_deg"]) == 3
    assert got == pytest.approx([round(x, 2) for x in lim["highest_trackable_el_deg"]], abs=0.006)
    des = json.loads((out / "design.json").read_text())
    rows = table(doc, "Azimuth axis")[1:]
    assert len(rows) == len(des["azimuth"]["pm_deg"]) >= 2
    assert [float(r[2]) for r in rows] == pytest.approx(des["azimuth"]["pm_deg"], rel=1e-3)


def test_toml_comments():
    text = (
        "# file header\n\n[a]\nx = 1  # trailing\n# above y\n# second line\ny = 'has # inside'\n"
        "z = \"s\"  # after string # with hash\n[b.c]\nw = { p = 1 }   # inline table\n"
    )
    c = toml_comments(text)
    assert c == {"a.x": "trailing", "a.y": "above y second line", "a.z": "after string # with hash",
                 "b.c.w": "inline table"}


def test_report_refuses_to_overwrite(built, capsys):
    design_path, out = built
    capsys.readouterr()
    assert main(["report", str(design_path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0] and str(out) in err[0]


def test_compare_two_designs(tmp_path):
    a = small_design(tmp_path, "small_a")
    text = a.read_text().replace("inertia_el90 = 1371.0", "inertia_el90 = 800.0")
    b = tmp_path / "small_b.toml"
    b.write_text(text.replace('name = "small_a"', 'name = "small_b"'))
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out), "--quiet", "--only", "disturbances,reference"]) == 0
    p = _Tables()
    p.feed((out / "compare.html").read_text())
    diff = {r[0]: r for r in table(p, "differ")}
    assert diff["mount.azimuth.inertia_el90"][2:] == ["1371", "800"]
    assert "design.name" in diff
    nums = json.loads((out / "compare.json").read_text())["designs"]
    # lower J_az90 -> lower azimuth torque at the top of the grid, in proportion to J_az(75)
    c2 = math.cos(math.radians(75)) ** 2
    ratio = (1600 * c2 + 800 * (1 - c2)) / (1600 * c2 + 1371 * (1 - c2))
    top = [n["disturbances"]["az_var_max_top_el_nm"] for n in nums]
    assert top[1] / top[0] == pytest.approx(ratio, rel=1e-9)


# ---------------------------------------------------------------------------- Chromium
class CDP:
    """A minimal Chrome DevTools protocol client over one page's websocket."""

    def __init__(self, ws_url: str):
        import websocket

        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.events: list[dict] = []
        self._id = 0

    def send(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_event(self, method: str, timeout: float = 30.0) -> dict:
        end = time.monotonic() + timeout
        for e in self.events:
            if e.get("method") == method:
                return e
        while time.monotonic() < end:
            msg = json.loads(self.ws.recv())
            self.events.append(msg)
            if msg.get("method") == method:
                return msg
        raise TimeoutError(method)

    def close(self):
        self.ws.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


JS_CHECK = """
(async () => {
  const imgs = [...document.images];
  const decoded = await Promise.all(imgs.map(i => i.decode().then(() => true, () => false)));
  return JSON.stringify({
    images: imgs.map((i, k) => ({w: i.naturalWidth, h: i.naturalHeight, ok: decoded[k],
                                 caption: (i.closest('figure')?.querySelector('figcaption')?.textContent || '')})),
    sections: [...document.querySelectorAll('section')].map(s => s.id),
    tables: [...document.querySelectorAll('table')].map(t => ({
        caption: t.caption ? t.caption.textContent : '', rows: t.rows.length})),
    title: document.title,
    height: document.documentElement.scrollHeight,
  });
})()
"""


@pytest.mark.skipif(not Path(CHROMIUM).exists() and os.environ.get("CI") != "true",
                    reason="chromium missing (apt-get install chromium; .ci/run does it, and there it is required)")
def test_report_in_headless_chromium(built, tmp_path):
    _, out = built
    port = _free_port()
    proc = subprocess.Popen(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", f"--user-data-dir={tmp_path / 'profile'}", f"--remote-debugging-port={port}",
         "--window-size=1280,900", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        ws_url = None
        end = time.monotonic() + 40
        while time.monotonic() < end and ws_url is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    ws_url = pages[0]["webSocketDebuggerUrl"]
            except OSError:
                time.sleep(0.2)
        assert ws_url, "chromium did not open its DevTools port"
        cdp = CDP(ws_url)
        for m in ("Runtime.enable", "Log.enable", "Page.enable", "Network.enable"):
            cdp.send(m)
        cdp.send("Emulation.setDeviceMetricsOverride", width=1280, height=900, deviceScaleFactor=1, mobile=False)
        cdp.events.clear()
        cdp.send("Page.navigate", url=(out / "report.html").resolve().as_uri())
        cdp.wait_event("Page.loadEventFired")
        res = cdp.send("Runtime.evaluate", expression=JS_CHECK, awaitPromise=True, returnByValue=True)
        info = json.loads(res["result"]["value"])
        shot = cdp.send("Page.captureScreenshot", format="png")
        h = min(int(info["height"]), 16000)
        full = cdp.send("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                        clip={"x": 0, "y": 0, "width": 1280, "height": h, "scale": 0.5})
        cdp.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()

    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    for name, data in (("report_screenshot.png", shot), ("report_fullpage.png", full)):
        png = base64.b64decode(data["data"])
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        (out / name).write_bytes(png)
        (SCREENSHOT_DIR / name).write_bytes(png)

    errors = [e for e in cdp.events if e.get("method") == "Runtime.exceptionThrown"]
    errors += [e for e in cdp.events if e.get("method") == "Runtime.consoleAPICalled"
               and e["params"].get("type") in ("error", "assert")]
    errors += [e for e in cdp.events if e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error"]
    assert not errors, errors
    requests = [e["params"]["request"]["url"] for e in cdp.events if e.get("method") == "Network.requestWillBeSent"]
    assert requests and all(u.startswith(("file:", "data:")) for u in requests), requests

    assert info["title"].startswith("seadrive design review")
    assert info["images"], "no figure in the report"
    for im in info["images"]:
        assert im["ok"] and im["w"] > 0 and im["h"] > 0, im
        assert im["caption"].startswith("Figure "), im
    assert expected_sections(built[0]) <= set(info["sections"])
    caps = [t["caption"] for t in info["tables"]]
    assert any("Table III" in c for c in caps) and any("Every parameter" in c for c in caps)
    assert all(t["rows"] >= 2 for t in info["tables"])


def test_a_skipped_chromium_test_is_said_loudly(tmp_path):
    """Without Chromium (outside CI) the browser test above is skipped, and pytest's summary says
    so in a red banner (tests/conftest.py): a run of a copy of the conftest on a test skipped with
    the browser test's own reason prints the banner; a run without that skip does not."""
    reason = next(m.kwargs["reason"] for m in test_report_in_headless_chromium.pytestmark if m.name == "skipif")
    (tmp_path / "conftest.py").write_text((Path(__file__).parent / "conftest.py").read_text())
    banner = "the report was NOT checked in headless Chromium"
    for skipped in (True, False):
        mark = f"@pytest.mark.skip(reason={reason!r})\n" if skipped else ""
        (tmp_path / "test_browser.py").write_text(f"import pytest\n\n\n{mark}def test_browser():\n    pass\n")
        p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                            str(tmp_path)], cwd=tmp_path, capture_output=True, text=True,
                           timeout=120, check=False)
        assert p.returncode == 0, p.stdout + p.stderr
        assert (banner in p.stdout) is skipped, p.stdout


def test_a_refusing_command_is_listed_and_ends_the_report_with_one_line(tmp_path, capsys):
    """A design the controller synthesis cannot meet (PM >= 89 deg): report written, problem listed, exit 2."""
    path = small_design(tmp_path, "impossible")
    path.write_text(set_key(path.read_text(), "controller.cascade", "phase_margin_deg", "89.0"))
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["report", str(path), "--out", str(out), "--quiet", "--only", "disturbances,design"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("seadrive: error: ") and str(path) in err[0] and "89" in err[0]
    doc = parse(out)
    assert "problems" in doc.sections and "disturbances" in doc.sections and "controllers" not in doc.sections


def test_parameter_sources_follow_the_design_base_chain():
    """A variant that extends tushev2015.toml documents its own keys; inherited keys keep the
    base file's comment, tagged with the base's name."""
    from seadrive.report.parameters import parameter_rows

    rows = {r[0]: r for r in parameter_rows(load_design(ROOT / "designs" / "tushev2015_baseline.toml"))}
    assert rows["mount.azimuth.inertia_el0"][4].startswith('kg m^2, Table II "AZ moment of inertia when EL is 0"')
    assert rows["mount.azimuth.inertia_el0"][4].endswith("(tushev2015.toml)")
    assert rows["controller.cascade.observer"][3] and rows["controller.cascade.observer"][1] is False
    assert rows["controller.cascade.observer"][4] == "design file"  # set, uncommented, in the variant itself
    assert rows["ship.heading_deg"][4] == "default"


def test_identified_values_beside_the_assumed_ones():
    """A design that extends another gets a table of exactly the values it changes, each beside
    its base's with the relative change: for the identified drive, every key its file sets
    (outside [design]) whose value differs from tushev2015.toml's, and no other."""
    import tomllib

    from seadrive.report.sections import _base_changes_blocks

    class Ctx:  # the two Context methods the block uses, returning their arguments
        def __init__(self, design):
            self.design = design

        def table(self, head, rows, caption, **kw):
            return head, rows, caption

        def text(self, t):
            return t

    ident = Path("designs/tushev2015_identified.toml")
    raw = tomllib.loads(ident.read_text())
    base = tomllib.loads(Path("designs/tushev2015.toml").read_text())

    def leaves(t, pre=""):
        for k, v in t.items():
            if isinstance(v, dict):
                yield from leaves(v, f"{pre}{k}.")
            else:
                yield f"{pre}{k}", v

    bl = dict(leaves(base))
    expected = {k for k, v in leaves(raw) if not k.startswith("design.") and bl.get(k) != v}
    [(head, rows, caption)] = _base_changes_blocks(Ctx(load_design(ident)))
    assert head[1] == "base (tushev2015.toml)"
    assert {r[0] for r in rows} == expected and len(expected) >= 13
    ours = dict(leaves(raw))
    for key, _b, _v, change, *_ in rows:  # the change from the exact values (3 digits shown)
        assert float(change.rstrip(" %")) == pytest.approx(100 * (ours[key] - bl[key]) / bl[key], rel=5e-3)
    assert _base_changes_blocks(Ctx(load_design("designs/tushev2015.toml"))) == []
