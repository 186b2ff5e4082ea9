"""The design-review report: one self-contained HTML file built from the other commands' results.

``seadrive report DESIGN`` runs every command the design supports (``disturbances``,
``reference``, ``models``, ``design``, ``simulate``, ... as they exist in :mod:`seadrive.cli`)
into one output folder, then writes ``report.html``: every figure embedded as a base64 PNG,
no script, no network, opens from disk. The JSON files of the commands stay beside it.

Adding a section is one small function::

    @section("reference", "Reference demand and trackable region", jobs=("reference",))
    def _reference(ctx: Context) -> list[str] | None:
        doc = ctx.json("reference.json")
        return [ctx.table(...), ctx.figure("reference_az_accel.png", "caption ...")]

A section whose job is not in :mod:`seadrive.cli` (not written yet) or not applicable to the
design is left out and listed under "Not in this report", never filled with placeholders.
``seadrive compare A B ...`` (:func:`build_compare`) puts the key numbers of several designs
side by side.
"""

from __future__ import annotations

import base64
import contextlib
import datetime as _dt
import hashlib
import html
import io
import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import Design, describe
from .outputs import write_json, write_text

__all__ = [
    "Context",
    "SECTIONS",
    "section",
    "build_report",
    "build_compare",
    "toml_comments",
    "parameter_rows",
    "table_iii_rows",
]

REPORT_FILE = "report.html"
#: figures of several panels side by side, shown across the page
WIDE_FIGURES = {"design_margins.png", "compare_inertia.png", "design_bode.png"}
COMPARE_FILE = "compare.html"


# --------------------------------------------------------------------------------------
# the section registry
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JobSpec:
    """One run of a command for the report: ``seadrive.cli.job_<command>(design, folder, quiet=, **kwargs)``.

    ``files()`` lists what it writes (for ``claim``), ``applies(design)`` says why it does not
    apply (``None`` when it does).
    """

    key: str
    command: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    files: Callable[[], list[str]] | None = None
    applies: Callable[[Design], str | None] | None = None
    func: Callable[..., dict[str, Any]] | None = None  # instead of a cli command


JOBS: dict[str, JobSpec] = {}


def job(key: str, command: str | None = None, *, files: Callable[[], list[str]] | None = None,
        applies: Callable[[Design], str | None] | None = None, func: Callable[..., dict[str, Any]] | None = None,
        **kwargs: Any) -> JobSpec:
    """Register a job the report may run (``key`` e.g. ``"simulate:grid"``, command ``"simulate"``)."""
    spec = JobSpec(key, command or key.split(":")[0], kwargs, files, applies, func)
    JOBS[key] = spec
    return spec


@dataclass(frozen=True)
class SectionSpec:
    """One report section: ``build(ctx)`` returns HTML blocks, or ``None`` to leave it out."""

    key: str
    title: str
    jobs: tuple[str, ...]
    build: Callable[[Context], list[str] | None]


SECTIONS: list[SectionSpec] = []


def section(
    key: str, title: str, *, jobs: tuple[str, ...] = ()
) -> Callable[[Callable[[Context], list[str] | None]], Callable[[Context], list[str] | None]]:
    """Register a report section (in the order of registration).

    Parameters
    ----------
    key
        HTML id of the section.
    title
        Heading.
    jobs
        Keys of :data:`JOBS` whose outputs the section shows; the report runs them first. The
        section is built when the first of them ran (``ctx.ran(key)`` tells about the others).
    """

    def deco(fn: Callable[[Context], list[str] | None]) -> Callable[[Context], list[str] | None]:
        SECTIONS.append(SectionSpec(key, title, tuple(jobs), fn))
        return fn

    return deco


# --------------------------------------------------------------------------------------
# context: what a section function gets
# --------------------------------------------------------------------------------------
@dataclass
class Context:
    """What a section function sees: the design, the output folder, the jobs' results.

    Attributes
    ----------
    design
        The validated design.
    folder
        Output folder holding the jobs' JSON and PNG files.
    results
        ``{job name: the dict the job returned}``.
    """

    design: Design
    folder: Path
    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    _n_fig: int = 0
    _n_tab: int = 0

    # ---- data
    def json(self, name: str) -> Any:
        """A JSON file of the output folder, or ``None`` when absent."""
        p = self.folder / name
        if not p.exists():
            return None
        return json.loads(p.read_text(encoding="utf-8"))

    def ran(self, job_key: str) -> bool:
        """Whether the report ran job ``job_key`` (a key of :data:`JOBS`) successfully."""
        return job_key in self.results

    def has(self, name: str) -> bool:
        """Whether the output folder holds ``name``."""
        return (self.folder / name).exists()

    # ---- HTML blocks
    def figure(self, src: str | Path | Any, caption: str, *, wide: bool = False) -> str:
        """An embedded figure with a numbered caption.

        Parameters
        ----------
        src
            A PNG file name in the output folder (or a path), or a matplotlib figure (rendered
            to PNG here and closed).
        caption
            What the figure shows, with units.
        """
        if hasattr(src, "savefig"):
            import matplotlib.pyplot as plt

            buf = io.BytesIO()
            src.savefig(buf, format="png", dpi=110, bbox_inches="tight")
            plt.close(src)
            data = buf.getvalue()
        else:
            p = Path(src)
            if not p.is_absolute() and not p.exists():
                p = self.folder / p
            data = p.read_bytes()
        self._n_fig += 1
        b64 = base64.b64encode(data).decode("ascii")
        cap = html.escape(caption)
        cls = ' class="wide"' if wide else ""
        return (
            f'<figure{cls}><img src="data:image/png;base64,{b64}" alt="{cap}">'
            f"<figcaption><b>Figure {self._n_fig}.</b> {cap}</figcaption></figure>"
        )

    def figures(self, items: Sequence[tuple[str, str]]) -> list[str]:
        """:meth:`figure` for each ``(file name, caption)`` whose file exists."""
        return [self.figure(n, c, wide=Path(n).name in WIDE_FIGURES) for n, c in items if self.has(n)]

    def table(
        self,
        headers: Sequence[str],
        rows: Sequence[Sequence[Any]],
        caption: str,
        *,
        num_cols: Sequence[int] | None = None,
        raw_cols: Sequence[int] = (),
        cls: str = "",
    ) -> str:
        """A real HTML table with a numbered caption; cells escaped (except ``raw_cols``)."""
        self._n_tab += 1
        num = set(range(1, len(headers))) if num_cols is None else set(num_cols)
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
        body = []
        for r in rows:
            if isinstance(r, str):  # a group heading row
                body.append(f'<tr class="group"><td colspan="{len(headers)}">{html.escape(r)}</td></tr>')
                continue
            cells = []
            for j, v in enumerate(r):
                txt = str(v) if j in raw_cols else html.escape(_cell(v))
                cells.append(f'<td class="num">{txt}</td>' if j in num else f"<td>{txt}</td>")
            body.append("<tr>" + "".join(cells) + "</tr>")
        c = f' class="{cls}"' if cls else ""
        cols = ""
        if cls == "params" and len(headers) == 5:
            cols = "<colgroup>" + "".join(f'<col class="{k}">' for k in "kvuds") + "</colgroup>"
        return (
            f"<table{c}><caption><b>Table {self._n_tab}.</b> {html.escape(caption)}</caption>{cols}"
            f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
        )

    @staticmethod
    def text(*paragraphs: str) -> str:
        """Paragraphs of escaped text."""
        return "".join(f"<p>{html.escape(p)}</p>" for p in paragraphs)

    @staticmethod
    def pre(text: str) -> str:
        """Preformatted text (command summaries)."""
        return f"<pre>{html.escape(text)}</pre>"


def _cell(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        return f"{v:.4g}"
    if isinstance(v, tuple | list):
        return ", ".join(_cell(x) for x in v) if v else "(none)"
    return str(v)


# --------------------------------------------------------------------------------------
# the design's parameters, with the TOML comments as their source
# --------------------------------------------------------------------------------------
_HEADER = re.compile(r"^\s*\[+\s*([A-Za-z0-9_.\-\" ]+?)\s*\]+\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def _trailing_comment(line: str) -> str:
    """The ``# comment`` at the end of a TOML line, ignoring ``#`` inside strings."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[i + 1 :].strip()
    return ""


def toml_comments(text: str) -> dict[str, str]:
    """Map ``section.key`` of a TOML text to the comment that documents it.

    The trailing comment of the key's line, else the block of comment lines right above the
    key. Multi-line arrays are not followed (their key's first line counts).
    """
    out: dict[str, str] = {}
    table = ""
    block: list[str] = []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            block = []
            continue
        if s.startswith("#"):
            block.append(s.lstrip("#").strip())
            continue
        m = _HEADER.match(line)
        if m and not _KEY.match(line):
            table = m.group(1).replace('"', "").replace(" ", "")
            block = []
            continue
        m = _KEY.match(line)
        if m:
            key = f"{table}.{m.group(1)}" if table else m.group(1)
            c = _trailing_comment(line)
            out[key] = c or " ".join(block)
        block = []
    return out


def parameter_rows(design: Design) -> list[tuple[str, Any, str, str, str]]:
    """``(key, value, unit, description, source)`` for every parameter of the design.

    ``source`` is the design file's comment on the key, "design file" for an uncommented key,
    and "default" for a key the file leaves out.
    """
    from .config import read_design_tables

    # the file and its [design] base chain: a key takes its comment from the file that sets it
    set_by: dict[str, str] = {}  # every key a file of the chain sets -> its source
    notes: dict[str, str] = {}  # every real comment (keys and tables), for keys left to defaults
    if design.source and Path(design.source).exists():
        files = read_design_tables(design.source)[1]
        for f in reversed(files):  # the base first, this file last
            text = f.read_text(encoding="utf-8")
            own = toml_comments(text)
            tag = "" if f == files[0] else f" ({f.name})"
            notes.update({k: f"{c}{tag}" for k, c in own.items() if c})
            for k in _present_keys(text):
                # its comment, else that of the enclosing table (an inline table's line, a
                # section's block), else "design file"
                kk, c = k, own.get(k, "")
                while not c and "." in kk:
                    kk = kk.rpartition(".")[0]
                    c = own.get(kk, "")
                set_by[k] = f"{c}{tag}" if c else f"design file{tag}"
    rows = []
    for key, value, unit, doc in describe(design):
        src = set_by.get(key, "")
        k = key
        while not src and k:
            src = notes.get(k, "")
            k = k.rpartition(".")[0]
        rows.append((key, value, unit, doc, src or "default"))
    return rows


def _present_keys(text: str) -> set[str]:
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return set()
    keys: set[str] = set()

    def walk(d: dict[str, Any], pre: str) -> None:
        for k, v in d.items():
            kk = f"{pre}.{k}" if pre else k
            keys.add(kk)
            if isinstance(v, dict):
                walk(v, kk)

    walk(doc, "")
    return keys


def _value_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value_text(x) for x in v) + "]" if v else "[]"
    if v is None:
        return "(none)"
    return str(v)


# --------------------------------------------------------------------------------------
# Table III: the paper's values next to this design's
# --------------------------------------------------------------------------------------
# Tushev & Drozdov (2015), Table III and section IV, as restored in PAPER-NOTES.md.
PAPER_TABLE_III = {
    "az_const_max": ("24.5", 24.5),
    "az_const_mean": ("15.5", 15.5),
    "az_var_el0": ("24.5", 24.5),
    "az_var_top": ("≈21 at EL ≈ 90° (−15 %)", 21.0),
    "el_max": ("12.7, near az 45°", 12.7),
    "el_az0_az90": ("lower than the maximum", None),
    "el_mean": ("about 5–6", None),
    "ratio_az": ("≈3× (section V)", 3.0),
    "ratio_el": ("≈6× (section V)", 6.0),
}


def _is_paper_case(design: Design) -> bool:
    """Whether the design has the paper's Table I motions and Table II inertias."""
    s, m = design.ship, design.mount
    try:
        return (
            (s.roll.amplitude_deg, s.roll.period_s, s.pitch.amplitude_deg, s.pitch.period_s) == (10, 12, 3, 7)
            and (s.yaw.amplitude_deg, s.yaw.period_s) == (5, 15)
            and m.azimuth.inertia_el0 == 1600
            and m.elevation.inertia == 200
        )
    except AttributeError:
        return False


def table_iii_rows(doc: dict[str, Any], design: Design) -> list[tuple[str, str, str, str]]:
    """Rows ``(quantity, paper, this design, where)`` from a ``disturbances.json`` document."""
    az = np.asarray(doc["grid"]["az_deg"], float)
    el = np.asarray(doc["grid"]["el_deg"], float)
    cmax = np.asarray(doc["azimuth"]["constant_inertia"]["max_nm"], float)
    cmean = np.asarray(doc["azimuth"]["constant_inertia"]["mean_nm"], float)
    vmax = np.asarray(doc["azimuth"]["variable_inertia"]["max_nm"], float)
    emax = np.asarray(doc["elevation"]["max_nm"], float)
    emean = np.asarray(doc["elevation"]["mean_nm"], float)
    paper = _is_paper_case(design)

    def p(key: str) -> str:
        return PAPER_TABLE_III[key][0] if paper else "—"

    def at(a: np.ndarray, fn: Callable[[np.ndarray], Any]) -> str:
        i, j = np.unravel_index(fn(a), a.shape)
        return f"az {az[j]:g}°, el {el[i]:g}°"

    rows = [
        ("AZ, constant J_az: max |M| (N·m)", p("az_const_max"), f"{cmax.max():.2f}", at(cmax, np.argmax)),
        ("AZ, constant J_az: mean |M| (N·m)", p("az_const_mean"), f"{cmean.max():.2f}", at(cmean, np.argmax)),
    ]
    i0 = int(np.argmin(el))
    itop = int(np.argmax(el))
    rows.append(("AZ, variable J_az(el): max |M| at the lowest EL (N·m)", p("az_var_el0"),
                 f"{vmax[i0].max():.2f}", f"el {el[i0]:g}°"))
    rows.append(("AZ, variable J_az(el): max |M| at the highest EL (N·m)", p("az_var_top"),
                 f"{vmax[itop].max():.2f}", f"el {el[itop]:g}° (top of the grid)"))
    rows.append(("EL: max |M| (N·m)", p("el_max"), f"{emax.max():.2f}", at(emax, np.argmax)))
    j0, j90 = int(np.argmin(np.abs(az - 0))), int(np.argmin(np.abs(az - 90)))
    rows.append(("EL: max |M| at the first / last grid azimuth (N·m)", p("el_az0_az90"),
                 f"{emax[:, j0].max():.2f} / {emax[:, j90].max():.2f}", f"az {az[j0]:g}° / {az[j90]:g}°"))
    rows.append(("EL: mean |M| over the grid (N·m)", p("el_mean"),
                 f"{emean.min():.2f} – {emean.max():.2f}", "min – max over the grid"))
    fa, fe = design.loads.azimuth.dry_friction_nm, design.loads.elevation.dry_friction_nm
    if fa > 0 and vmax.max() > 0:
        rows.append(("AZ: dry friction / max |M|", p("ratio_az"), f"{fa / cmax.max():.1f}×", f"dry friction {fa:g} N·m"))
    if fe > 0 and emax.max() > 0:
        rows.append(("EL: dry friction / max |M|", p("ratio_el"), f"{fe / emax.max():.1f}×", f"dry friction {fe:g} N·m"))
    return rows


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
@section("design", "The design")
def _design_section(ctx: Context) -> list[str]:
    d = ctx.design
    src = Path(d.source)
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:16] if src.exists() else "—"
    blocks = [
        ctx.text(d.design.description or "(no description in the design file)"),
        ctx.table(
            ["item", "value"],
            [("design name", d.name), ("design file", str(src)), ("file SHA-256 (first 16 hex digits)", digest)],
            "Design file",
            num_cols=(),
        ),
    ]
    rows: list[Any] = []
    group = None
    for key, value, unit, doc, source in parameter_rows(d):
        top = key.split(".")[0]
        if top != group:
            group = top
            rows.append(f"[{top}]")
        rows.append((key, _value_text(value), unit or "—", doc, source))
    blocks.append(
        ctx.table(
            ["key", "value", "unit", "description", "source"],
            rows,
            "Every parameter of the design with its unit; source: the design file's comment on the key, "
            "'design file' when the key is given without comment, 'default' when the file leaves it out.",
            num_cols=(1,),
            cls="params",
        )
    )
    return blocks


@section("disturbances", "Disturbance torques from ship motion (the paper's study)", jobs=("disturbances",))
def _disturbances_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("disturbances.json")
    if doc is None:
        return None
    d = ctx.design
    st = d.study
    assert st is not None
    paper = _is_paper_case(d)
    blocks = [
        ctx.text(
            f"Each grid point is simulated for {st.duration_s:g} s at {st.dt_s:g} s with the design's harmonic "
            f"ship motions; axes {st.axes}, ship angular accelerations from {st.rates} rates, grid azimuth = "
            f"{st.azimuth_of.replace('_', ' ')}. |M| is the dynamic torque J·(u·ω̇) of each axis; 'mean' is the "
            "time mean of |M| over the run.",
            "The paper column is Tushev & Drozdov (2015), Table III and section V, as restored in PAPER-NOTES.md."
            if paper
            else "This design does not have the paper's ship motions and inertias, so the paper's values are not "
            "shown next to it.",
        ),
        ctx.table(
            ["quantity", "paper", "seadrive", "where"],
            table_iii_rows(doc, d),
            "Table III reproduced: maxima and means of the ship-motion torques over the study grid.",
            num_cols=(2,),
        ),
    ]
    j0, j90 = d.mount.azimuth.inertia_el0, d.mount.azimuth.j90
    blocks += ctx.figures(
        [
            ("disturbances_az_var_max.png",
             f"Azimuth axis, variable inertia J_az(el) from {j0:g} to {j90:g} kg·m²: max |M| (N·m) over target "
             "azimuth and elevation (deg) (paper Fig. 8)."),
            ("disturbances_az_var_mean.png", "Azimuth axis, variable inertia: time mean of |M| (N·m) (paper Fig. 9)."),
            ("disturbances_el_max.png", "Elevation axis: max |M| (N·m) over the grid (paper Fig. 10)."),
            ("disturbances_el_mean.png", "Elevation axis: time mean of |M| (N·m) (paper Fig. 11)."),
            ("disturbances_az_const_max.png",
             f"Azimuth axis, constant inertia J_az = {j0:g} kg·m²: max |M| (N·m), flat over the grid."),
            ("disturbances_az_const_mean.png", "Azimuth axis, constant inertia: time mean of |M| (N·m)."),
        ]
    )
    return blocks




def _lim(x: float | None, fmt: str = "{:.3g}") -> str:
    return "—" if x is None or not math.isfinite(x) else fmt.format(x)


def _az_label(d: Design) -> str:
    st = d.study
    if st is not None and st.azimuth_of == "elevation_axis":
        return "grid azimuth: EL-axis direction from bow (deg)"
    return "target azimuth from bow (deg)"


def _trackable_top(el: np.ndarray, ok: np.ndarray) -> list[float | None]:
    """Per azimuth: the highest grid elevation up to which every grid point is trackable."""
    out: list[float | None] = []
    order = np.argsort(el)
    for j in range(ok.shape[1]):
        top = None
        for i in order:
            if not ok[i, j]:
                break
            top = float(el[i])
        out.append(top)
    return out


@section("reference", "Reference demand and trackable region", jobs=("reference",))
def _reference_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("reference.json")
    if not doc or "grid" not in doc:
        return None
    d = ctx.design
    az = np.asarray(doc["grid"]["az_deg"], float)
    el = np.asarray(doc["grid"]["el_deg"], float)
    A, E = doc["azimuth"], doc["elevation"]
    ok = np.asarray(doc["trackable"], bool)
    dr = d.drive
    assert dr is not None
    lim = ctx.json("reference_limits.json") or {}
    top = lim.get("highest_trackable_el_deg") or doc.get("highest_el_deg") or _trackable_top(el, ok)
    why = lim.get("limited_by") or doc.get("limited_by") or [""] * az.size
    aacc = np.asarray(A["accel_max_rad_s2"], float)
    ator = np.asarray(A["torque_max_nm"], float)
    arate = np.asarray(A["rate_max_deg_s"], float)
    etor = np.asarray(E["torque_max_nm"], float)
    if ok.size == 1 and getattr(d, "target", None) is not None and not ctx.ran("disturbances"):
        return _reference_target_blocks(ctx, doc, dr)
    blocks = [ctx.text(
        "Each study target is followed under the ship's motion; the deck-frame axis rate, acceleration and the "
        "motor torque the drive needs (J·acceleration plus the disturbance torques) are maxima of absolute values "
        f"over the run. Drive limits: azimuth {dr.azimuth.torque_max_nm:g} N·m and {dr.azimuth.speed_max_deg_s:g} "
        f"deg/s, elevation {dr.elevation.torque_max_nm:g} N·m and {dr.elevation.speed_max_deg_s:g} deg/s. "
        f"{int(ok.sum())} of {ok.size} grid points are trackable."
    )]
    grid_top = _trackable_top(el, ok)
    rows = []
    for j, a in enumerate(az):
        g = grid_top[j]
        i = int(np.argmin(np.abs(el - g))) if g is not None else None
        rows.append((f"{a:g}", _lim(top[j], "{:.2f}") if top[j] is not None else "none",
                     why[j] if j < len(why) else "", "—" if g is None else f"{g:g}",
                     *((arate[i, j], aacc[i, j], ator[i, j]) if i is not None else ("—",) * 3)))
    blocks.append(ctx.table(
        ["azimuth (deg)", "highest trackable EL (deg)", "limited by", "highest trackable grid EL (deg)",
         "AZ rate there (deg/s)", "AZ accel there (rad/s²)", "AZ torque there (N·m)"],
        rows, "Trackable region: for each grid azimuth, the highest elevation the drives can follow, and the "
        "demand at the highest trackable grid point", num_cols=(1, 3, 4, 5, 6),
    ))
    dist = ctx.json("disturbances.json")
    itop = int(np.argmax(el))
    cmp_rows = [
        (f"AZ acceleration demand at EL {el[itop]:g}° (rad/s²)", f"{aacc[itop].min():.3g} – {aacc[itop].max():.3g}"),
        (f"AZ motor torque demand at EL {el[itop]:g}° (N·m)", f"{ator[itop].min():.4g} – {ator[itop].max():.4g}"),
        (f"EL motor torque demand at EL {el[itop]:g}° (N·m)", f"{etor[itop].min():.4g} – {etor[itop].max():.4g}"),
    ]
    if dist:
        vmax = np.asarray(dist["azimuth"]["variable_inertia"]["max_nm"], float)
        cmp_rows.append(("AZ ship-motion disturbance torque, max over the grid (N·m)", f"{vmax.max():.3g}"))
    cmp_rows.append(("AZ / EL drive torque limit (N·m)", f"{dr.azimuth.torque_max_nm:g} / {dr.elevation.torque_max_nm:g}"))
    blocks.append(ctx.table(["quantity", "value"], cmp_rows,
                            "What the reference demands next to the disturbance torques and the drive limits"))
    pngs = [Path(f) for f in ctx.results.get("reference", {}).get("files", []) if str(f).endswith(".png")]
    if pngs:
        for f in pngs:
            blocks.append(ctx.figure(f, _REFERENCE_CAPTIONS.get(f.name, _caption_from_name(f.name))))
        return blocks
    from . import plots

    mask = ~ok
    lab = {"az_label": _az_label(d), "el_label": "target elevation above deck (deg)"}
    blocks.append(ctx.figure(
        plots.grid_map(az, el, aacc, title="Azimuth acceleration demand (max |q̈_az|)", zlabel="rad/s²",
                       mask=mask, mask_label="not trackable", **lab),
        "Azimuth acceleration demand (rad/s²) over target azimuth and elevation (deg); hatched: not trackable.",
    ))
    blocks.append(ctx.figure(
        plots.grid_map(az, el, ator, title="Azimuth motor torque demand", zlabel="N·m", mask=mask,
                       mask_label="not trackable", contours=(dr.azimuth.torque_max_nm,), **lab),
        f"Azimuth motor torque demand (N·m) over target azimuth and elevation (deg); red contour: the "
        f"{dr.azimuth.torque_max_nm:g} N·m limit; hatched: not trackable.",
    ))
    return blocks


def _reference_target_blocks(ctx: Context, doc: dict[str, Any], dr: Any) -> list[str]:
    """The reference section for a design's single ``[target]`` (``reference.json`` is 1 x 1)."""
    A, E = doc["azimuth"], doc["elevation"]
    ok = bool(doc["trackable"][0][0])
    rows = []
    for axis, q, lim in (("azimuth", A, dr.azimuth), ("elevation", E, dr.elevation)):
        rows.append((axis, q["rate_max_deg_s"][0][0], lim.speed_max_deg_s, q["accel_max_rad_s2"][0][0],
                     q["torque_max_nm"][0][0], lim.torque_max_nm))
    tg = ctx.design.target
    blocks = [
        ctx.text(f"The design's {getattr(tg, 'kind', '')} target is followed under the ship's motion for the whole run; "
                 f"at its highest elevation it stands at earth azimuth {doc['grid']['az_deg'][0]:.2f}° and elevation "
                 f"{doc['grid']['el_deg'][0]:.2f}°. Maxima of absolute values over the run. Trackable with the "
                 f"[drive] limits: {'yes' if ok else 'NO'}."),
        ctx.table(["axis", "rate max (deg/s)", "speed limit (deg/s)", "acceleration max (rad/s²)",
                   "motor torque max (N·m)", "torque limit (N·m)"], rows,
                  "What the target's deck-frame reference demands of each drive, against the limits"),
    ]
    for f in [Path(f) for f in ctx.results.get("reference", {}).get("files", []) if str(f).endswith(".png")]:
        blocks.append(ctx.figure(f, _REFERENCE_CAPTIONS.get(f.name, _caption_from_name(f.name))))
    return blocks


_GRID = "over grid azimuth and target elevation (deg), maxima over the run"
_REFERENCE_CAPTIONS: dict[str, str] = {
    "reference_az_rate.png": f"Azimuth rate demand |q̇_az| (deg/s) {_GRID}.",
    "reference_az_accel.png": f"Azimuth acceleration demand |q̈_az| (rad/s²) {_GRID}.",
    "reference_az_torque.png": f"Azimuth motor torque demand, J_az(el)·q̈_az plus the disturbance torques (N·m), {_GRID}.",
    "reference_el_rate.png": f"Elevation rate demand |q̇_el| (deg/s) {_GRID}.",
    "reference_el_accel.png": f"Elevation acceleration demand |q̈_el| (rad/s²) {_GRID}.",
    "reference_el_torque.png": f"Elevation motor torque demand, J_el·q̈_el plus the disturbance torques (N·m), {_GRID}.",
    "reference_trackable.png": "Feasibility: the largest ratio of demand to drive limit (torque or speed, either axis) "
    "over grid azimuth and target elevation (deg); line: the highest trackable elevation per azimuth, refined "
    "to 0.01 deg.",
    "reference_track.png": "The design's target: deck-frame axis angles (deg), rates (deg/s) and accelerations "
    "(rad/s²) against time (s), with the drive limits dotted.",
}


def _caption_from_name(name: str) -> str:
    stem = Path(name).stem.replace("_", " ")
    return f"{stem} (written by the command; axis labels carry the units)."


@section("models", "Plant family: the drive models over elevation", jobs=("models",))
def _models_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("models.json")
    if not doc:
        return None
    blocks = [ctx.text(
        "Torque → load-speed model of each axis (mechanics as in [drive.<axis>]), one per study elevation; "
        "the azimuth inertia follows J_az(el). DC gain in (rad/s)/(N·m); poles in rad/s."
    )]
    for axis in ("azimuth", "elevation"):
        rows = doc.get(axis) or []
        if not rows:
            continue
        same = all(r.get("poles") == rows[0].get("poles") for r in rows)
        show = rows[:1] if same else rows
        trs = []
        for r in show:
            poles = [complex(*p) for p in r.get("poles", [])]
            slow = min((abs(p) for p in poles), default=float("nan"))
            trs.append((
                f"{r['el_deg']:g}" + (" (all)" if same else ""),
                r.get("dc_gain"),
                slow,
                r.get("resonance_hz"),
                r.get("antiresonance_hz"),
                len(poles),
            ))
        blocks.append(ctx.table(
            ["elevation (deg)", "DC gain ((rad/s)/(N·m))", "slowest |pole| (rad/s)", "resonance (Hz)",
             "anti-resonance (Hz)", "poles"],
            trs,
            f"{axis.capitalize()} drive: torque → load-speed model"
            + (" (identical at every elevation)" if same else " at each study elevation"),
        ))
    blocks += ctx.figures([
        ("models_bode_azimuth.png", "Azimuth drive: Bode magnitude (dB of (rad/s)/(N·m)) and phase (deg) against "
         "frequency (Hz) of torque → load speed and torque → motor speed, one curve per study elevation "
         "(colour), the constant-J_az0 model dashed; bottom row: gain relative to the constant-J model (dB)."),
        ("models_bode_elevation.png", "Elevation drive: Bode magnitude (dB of (rad/s)/(N·m)) and phase (deg) against "
         "frequency (Hz); the elevation plant does not depend on elevation."),
    ])
    return blocks


def _axis_spec(d: Design) -> dict[str, float]:
    c = getattr(d, "controller", None)
    cs = getattr(c, "cascade", None) if c is not None else None
    if cs is None:
        return {}
    return {"gm_db": cs.gain_margin_db, "pm_deg": cs.phase_margin_deg, "ms": cs.ms_max}


def _controller_figures(ctx: Context, doc: dict[str, Any]) -> list[str]:
    import matplotlib.pyplot as plt

    spec = _axis_spec(ctx.design)
    blocks = []
    # margins over elevation
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6))
    for axis, c in (("azimuth", "C0"), ("elevation", "C1")):
        a = doc.get(axis)
        if not a:
            continue
        for ax, key, lab in zip(axs, ("gm_db", "pm_deg", "ms"), ("gain margin (dB)", "phase margin (deg)", "Ms"),
                                strict=True):
            ax.plot(a["el_deg"], [np.nan if v is None else v for v in a[key]], "o-", ms=3, color=c,
                    label=f"{axis} ({a.get('schedule', '')})")
            ax.set(xlabel="elevation (deg)", ylabel=lab)
    for ax, key in zip(axs, ("gm_db", "pm_deg", "ms"), strict=True):
        if key in spec:
            ax.axhline(spec[key], color="r", ls="--", lw=1, label="spec")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Stability margins of the position loop over elevation (variable-J plant)")
    fig.tight_layout()
    blocks.append(ctx.figure(fig, "Gain margin (dB), phase margin (deg) and sensitivity peak Ms of each axis at "
                              "every grid elevation (deg), on the variable-J plant; red dashed: the design's spec.",
                             wide=True))
    return blocks


@section("controllers", "Controllers: margins, Bode, Nyquist, steps, sensitivity", jobs=("design",))
def _controllers_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("design.json")
    if not doc:
        return None
    spec = _axis_spec(ctx.design)
    blocks = []
    if spec:
        blocks.append(ctx.text(f"Specification: gain margin ≥ {spec['gm_db']:g} dB, phase margin ≥ {spec['pm_deg']:g}°, "
                               f"Ms ≤ {spec['ms']:g}, at every grid elevation on the variable-J plant."))
    for axis in ("azimuth", "elevation"):
        a = doc.get(axis)
        if not a:
            continue
        n = len(a.get("el_deg", []))
        fails = []
        rows = []
        for k in range(n):
            vals = {key: (a.get(key) or [None] * n)[k] for key in
                    ("gm_db", "pm_deg", "crossover_hz", "bandwidth_hz", "ms", "mt")}
            stable = (a.get("stable") or [True] * n)[k]
            meets = bool(stable) and all(v is not None for v in vals.values()) and (
                not spec or (vals["gm_db"] >= spec["gm_db"] and vals["pm_deg"] >= spec["pm_deg"]
                             and vals["ms"] <= spec["ms"]))
            if not meets:
                fails.append(a["el_deg"][k])
            rows.append((a["el_deg"][k], *vals.values(), "yes" if stable else "NO", "yes" if meets else "NO"))
        blocks.append(ctx.table(
            ["elevation (deg)", "GM (dB)", "PM (deg)", "crossover (Hz)", "bandwidth (Hz)", "Ms", "Mt", "stable",
             "meets spec"],
            rows, f"{axis.capitalize()} axis, {a.get('schedule', '')} design: margins of the position loop at every "
                  "grid elevation (variable-J plant)", num_cols=range(0, 7)))
        if fails:
            blocks.append(ctx.text(f"{axis.capitalize()}: the spec is NOT met at elevations "
                                   f"{', '.join(f'{e:g}' for e in fails)} deg."))
        steps = a.get("step_info") or []
        if steps:
            keys = list(steps[0])
            idx = range(len(steps)) if len(steps) <= 5 else sorted({0, len(steps) // 2, len(steps) - 1})
            blocks.append(ctx.table(["elevation (deg)", *[k.replace("_", " ") for k in keys]],
                                    [(a["el_deg"][k], *[steps[k].get(kk) for kk in keys]) for k in idx],
                                    f"{axis.capitalize()} axis: step responses (reference and disturbance step) at the "
                                    "lowest, middle and highest grid elevation", num_cols=range(0, len(keys) + 1)))
    alt = doc.get("alternative")
    if alt:
        rows = []
        for axis in ("azimuth", "elevation"):
            for name, a in ((doc.get(axis, {}).get("schedule", "main"), doc.get(axis)), (alt.get("schedule"), alt.get(axis))):
                if not a:
                    continue
                gm = [v for v in a.get("gm_db", []) if v is not None]
                pm = [v for v in a.get("pm_deg", []) if v is not None]
                ms = [v for v in a.get("ms", []) if v is not None]
                fails = a.get("fails_at_el_deg") or []
                rows.append((axis, name, min(gm) if gm else None, min(pm) if pm else None, max(ms) if ms else None,
                             ", ".join(f"{e:g}" for e in fails) if fails else "none"))
        blocks.append(ctx.table(
            ["axis", "schedule", "smallest GM (dB)", "smallest PM (deg)", "largest Ms", "spec missed at EL (deg)"],
            rows, "Constant-J design versus the elevation-scheduled design, both on the variable-J plant "
            "(worst case over the grid elevations)", num_cols=(2, 3, 4)))
    trk = doc.get("predicted_tracking") or []
    if trk:
        keys = [k for k in trk[0] if k not in ("los_az_deg", "el_deg")]
        blocks.append(ctx.table(
            ["LOS azimuth (deg)", "elevation (deg)", *[k.replace("_arcsec", " (arcsec)").replace("_s", " (s)")
                                                      .replace("_", " ") for k in keys]],
            [(t.get("los_az_deg"), t.get("el_deg"), *[t.get(k) for k in keys]) for t in trk],
            "Tracking error the design predicts for the Table I reference, from the closed-loop frequency response "
            "at the ship-motion frequencies (compare with the simulation below)", num_cols=range(0, 2 + len(keys))))
    blocks += _controller_figures(ctx, doc) if not ctx.has("design_margins.png") else []
    for f in ctx.results.get("design", {}).get("files", []):
        if str(f).endswith(".png"):
            name = Path(f).name
            blocks.append(ctx.figure(Path(f), _DESIGN_CAPTIONS.get(name, _caption_from_name(name)),
                                     wide=name in WIDE_FIGURES))
    return blocks


_DESIGN_CAPTIONS: dict[str, str] = {
    "design_bode.png": "Bode magnitude (dB) and phase (deg) against frequency (Hz) of the open position loop L of "
    "each axis, broken at the plant input, with the crossover, gain margin and phase margin marked; one curve per "
    "grid elevation.",
    "design_nyquist.png": "Nyquist plot of L near −1 (Re L, Im L) for each axis, with the circle |1+L| = 1/Ms of "
    "the spec.",
    "design_steps.png": "Step responses against time (s): unit position-reference step (feedback only, angle per step) and "
    "a 50 N·m disturbance-torque step on the load (angle error in arcsec), per axis and elevation.",
    "design_sensitivity.png": "Sensitivity |S| = |1/(1+L)| and complementary sensitivity |T| = |L/(1+L)| (dB) "
    "against frequency (Hz) for each axis, with the Ms bound.",
    "design_margins.png": "Gain margin (dB), phase margin (deg) and Ms of the constant-J and the scheduled design "
    "at every grid elevation (deg), on the variable-J plant, with the spec.",
}


_GOAL = {"rms": 1.0, "max": 5.0}


@section("closed-loop", "Closed-loop results: pointing error",
         jobs=("simulate", "simulate:grid", "simulate:compare_inertia"))
def _simulate_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("simulate.json")
    if not doc:
        return None
    pe = doc.get("pointing_error_arcsec", {})
    rows = []
    for k, lab in (("los", "drive line of sight (los)"), ("total_los", "total line of sight (incl. attitude sensor)"),
                   ("azimuth", "azimuth, on sky (Δaz·cos el)"), ("elevation", "elevation")):
        if k in pe:
            rows.append((lab, pe[k].get("rms"), pe[k].get("p95"), pe[k].get("max")))
    los = pe.get("los", {})
    met = los.get("rms", math.inf) <= _GOAL["rms"] and los.get("max", math.inf) <= _GOAL["max"]
    sim = ctx.design.simulation if hasattr(ctx.design, "simulation") else None
    where = (f" Target at grid azimuth {sim.target_az_deg:g}°, elevation {sim.target_el_deg:g}°, "
             f"{sim.duration_s:g} s." if sim is not None else "")
    blocks = [ctx.text(f"Controller: {doc.get('controller', '?')}; statistics after a settling window of "
                       f"{doc.get('settle_s', float('nan')):g} s.{where} Goal: los RMS ≤ {_GOAL['rms']:g} arcsec and "
                       f"max ≤ {_GOAL['max']:g} arcsec: {'MET' if met else 'NOT met'}.")]
    blocks.append(ctx.table(["error", "RMS (arcsec)", "p95 (arcsec)", "max (arcsec)"], rows,
                            "Pointing error of the closed loop (single run)"))
    tp, sf = doc.get("torque_peak_nm", {}), doc.get("saturated_fraction", {})
    dr = ctx.design.drive
    trs = []
    for axis in ("azimuth", "elevation"):
        if axis in tp:
            lim = getattr(dr, axis).torque_max_nm if dr else None
            trs.append((axis, tp.get(axis), lim, sf.get(axis)))
    if trs:
        blocks.append(ctx.table(["axis", "peak torque (N·m)", "limit (N·m)", "time saturated (fraction)"], trs,
                                "Motor torque of the closed loop (single run)"))
    blocks += _limits_blocks(ctx, ctx.json("simulate_limits.json"), "the single run")
    for key in ("simulate", "simulate:grid", "simulate:compare_inertia"):
        if key == "simulate:grid" and ctx.ran(key):
            g = ctx.json("simulate_grid.json")
            if g:
                blocks += _grid_blocks(ctx, g)
                gl = ctx.json("simulate_grid_limits.json")
                blocks += _limits_blocks(ctx, gl, f"the grid's worst point ({gl.get('target')})" if gl else "")
        if key == "simulate:compare_inertia" and ctx.ran(key):
            c = ctx.json("compare_inertia.json")
            if c:
                blocks += _inertia_blocks(ctx, c)
        for f in ctx.results.get(key, {}).get("files", []):
            if str(f).endswith(".png"):
                name = Path(f).name
                blocks.append(ctx.figure(Path(f), _SIMULATE_CAPTIONS.get(name, _caption_from_name(name)),
                                         wide=name in WIDE_FIGURES))
    return blocks


def _limits_blocks(ctx: Context, lim: dict[str, Any] | None, what: str) -> list[str]:
    """The limiting-term table of a ``simulate*_limits.json`` document."""
    if not lim or not lim.get("without"):
        return []
    base = lim.get("baseline", {})
    lrows = [("(nothing off: baseline)", base.get("los_rms_arcsec"), base.get("los_max_arcsec"), 1.0, 1.0)]
    failed = []
    for term, v in lim["without"].items():
        if "error" in v:
            lrows.append((term, "not run ¹", None, None, None))
            failed.append(f"{term}: {v['error']}")
        else:
            lrows.append((term, v.get("los_rms_arcsec"), v.get("los_max_arcsec"), v.get("rms_reduction_factor"),
                          v.get("max_reduction_factor")))
    out = [ctx.table(
        ["term switched off", "los RMS (arcsec)", "los max (arcsec)", "RMS reduction (×)", "max reduction (×)"],
        lrows, f"What limits the error of {what}, measured: the run repeated with one term switched off at a time "
               f"({lim.get('method', '')}). Limiting term: {lim.get('limiting_term_rms')} (RMS), "
               f"{lim.get('limiting_term_max')} (max).")]
    if failed:
        out.append(ctx.text(*[f"¹ {f}" for f in failed]))
    return out


def _grid_blocks(ctx: Context, g: dict[str, Any]) -> list[str]:
    pe = g["pointing_error_arcsec"]["los"]
    rms, mx = np.asarray(pe["rms"], float), np.asarray(pe["max"], float)
    met = np.asarray(g.get("goal_met", []), bool)
    az, el = g["grid"]["az_deg"], g["grid"]["el_deg"]
    rows = []
    for i, e in enumerate(el):
        rows.append((f"{e:g}", float(rms[i].max()), float(mx[i].max()),
                     f"{int(met[i].sum())} / {met.shape[1]}" if met.size else "—"))
    return [ctx.text(
        f"The whole study grid ({len(az)} × {len(el)} targets, controller {g.get('controller')}, J_az "
        f"{'variable' if g.get('variable_inertia') else 'constant'}), {g.get('wall_s', float('nan')):.1f} s on "
        f"{g.get('workers')} processes; goal met at {int(met.sum()) if met.size else 0} of {rms.size} points."),
        ctx.table(["elevation (deg)", "worst los RMS over azimuth (arcsec)", "worst los max (arcsec)",
                   "azimuths meeting the goal"], rows, "Drive line-of-sight error over the study grid, per elevation")]


def _inertia_blocks(ctx: Context, c: dict[str, Any]) -> list[str]:
    els = c.get("el_deg", [])
    rows = []
    for case in c.get("cases", []):
        res = {r["el_deg"]: r for r in case.get("results", [])}
        cells = []
        for e in els:
            r = res.get(e)
            cells.append("—" if r is None else f"{r['los_rms_arcsec']:.3g} / {r['los_max_arcsec']:.3g}")
        rows.append((case.get("case", "?"), *cells))
    ij = c.get("inertia_kg_m2", {})
    return [ctx.table(
        ["case", *[f"EL {e:g}°: RMS / max (arcsec)" for e in els]], rows,
        f"Constant versus variable inertia (J_az {ij.get('el0', 0):g} → {ij.get('el90', 0):g} kg·m²): drive LOS error "
        f"RMS / max after {c.get('settle_s', 0):g} s, target azimuth {c.get('target_az_deg', 0):g}°, same sea and seed",
        num_cols=range(1, 1 + len(els)))]


_SIMULATE_CAPTIONS: dict[str, str] = {
    "simulate_errors.png": "Pointing error (arcsec) against time (s): drive line of sight (los), total line of sight "
    "and the per-axis errors, the settling window shaded; below, the ship's roll, pitch and yaw (deg).",
    "simulate_histogram.png": "Distribution of the pointing errors (probability density, 1/arcsec) after the settling "
    "window: line-of-sight errors (left) and per-axis errors on the sky (right), in arcsec.",
    "simulate_torque.png": "Motor torque (N·m) of each axis against time (s), with its limit dashed and the settling "
    "window shaded.",
    "simulate_grid_los_rms.png": "Drive line-of-sight error RMS (arcsec) at every study target, over grid azimuth "
    "and elevation (deg); red contour: the 1 arcsec goal.",
    "simulate_grid_los_max.png": "Drive line-of-sight error max (arcsec) at every study target, over grid azimuth "
    "and elevation (deg); red contour: the 5 arcsec goal.",
    "compare_inertia.png": "Constant versus variable J_az: drive LOS error RMS (left) and max (right) in arcsec "
    "against target elevation (deg), for each plant/controller case; dotted: the goal.",
}


MPC_TIMING_FILES = ["mpc_timing.json", "mpc_timing.png"]
MPC_TIMING_MAX_S = 20.0


def _mpc_applies(d: Design) -> str | None:
    c = getattr(d, "controller", None)
    if c is None:
        return "no [controller] in the design"
    if getattr(c, "mpc", None) is None and getattr(c, "default", "") not in ("mpc", "nmpc"):
        return "no MPC in the design ([controller.mpc] absent, [controller] default not an MPC)"
    return None


def job_mpc_timing(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Per-step solve times of the design's MPC in a closed-loop run: ``mpc_timing.json``, a histogram PNG.

    The run is the design's single ``[simulation]`` run, cut to :data:`MPC_TIMING_MAX_S`; the
    times include the Python-side update of the QP/NLP, as the controller measures them.
    """
    import dataclasses

    import matplotlib.pyplot as plt

    from .cli import _say
    from .simulate import Simulator

    c = design.controller
    names = ["nmpc"] if getattr(c, "default", "") == "nmpc" else ["mpc"]
    sim_cfg = design.simulation
    d = design
    if sim_cfg.duration_s > MPC_TIMING_MAX_S:
        d = dataclasses.replace(design, simulation=dataclasses.replace(
            sim_cfg, duration_s=MPC_TIMING_MAX_S, settle_s=min(sim_cfg.settle_s, MPC_TIMING_MAX_S / 4)))
    doc: dict[str, Any] = {"duration_s": d.simulation.duration_s, "controllers": {}}
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    lines = []
    for name in names:
        sim = Simulator(d, name)
        res = sim.run()
        stats = getattr(sim.controller, "stats", None)
        sd = stats.to_dict() if hasattr(stats, "to_dict") else {}
        rd = res.to_dict()
        doc["controllers"][name] = {"stats": sd, "pointing_error_arcsec": rd["pointing_error_arcsec"],
                                    "torque_peak_nm": rd["torque_peak_nm"]}
        ts = np.asarray(getattr(stats, "solve_s", []) or [], float) * 1e6
        if ts.size:
            ax.hist(ts, bins=np.logspace(math.log10(max(ts.min(), 1.0)), math.log10(ts.max() * 1.01), 60),
                    histtype="step", lw=1.4, label=f"{name}: median {np.median(ts):.0f} µs, p99 "
                    f"{np.percentile(ts, 99):.0f} µs")
        lines.append(f"MPC timing, {design.name}, {name}: {sd.get('solves', 0)} solves, median "
                     f"{sd.get('median_us', float('nan')):.0f} us, p99 {sd.get('p99_us', float('nan')):.0f} us, "
                     f"{sd.get('failures', 0)} failed, {sd.get('fallback', 0)} fallback steps")
    ax.set_xscale("log")
    ax.set(xlabel="solve time per MPC step, incl. the Python-side update (µs)", ylabel="steps",
           title=f"{design.name}: MPC solve time over a {d.simulation.duration_s:g} s closed-loop run")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    from .outputs import save_figure

    files = [write_json(folder / "mpc_timing.json", doc), save_figure(fig, folder / "mpc_timing.png")]
    _say(quiet, *lines)
    return {"doc": doc, "files": files}


job("mpc_timing", func=job_mpc_timing, files=lambda: list(MPC_TIMING_FILES), applies=_mpc_applies)


@section("mpc", "MPC timing", jobs=("mpc_timing",))
def _mpc_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("mpc_timing.json")
    if not doc:
        return None
    rows = []
    for name, v in doc.get("controllers", {}).items():
        st, pe = v.get("stats", {}), v.get("pointing_error_arcsec", {}).get("los", {})
        rows.append((name, st.get("solves"), st.get("median_us"), st.get("p99_us"), st.get("iters_median"),
                     st.get("failures"), st.get("fallback"), st.get("rebuilds"), pe.get("rms"), pe.get("max")))
    sim = ctx.json("simulate.json")
    blocks = [ctx.text(
        f"A {doc.get('duration_s', 0):g} s closed-loop run of the design's single target with the MPC; times per "
        "step include the Python-side update of the problem. Targets of the MPC issue: OSQP MPC at N = 20 median "
        "≤ 60 µs and p99 ≤ 250 µs; CasADi NMPC at N = 20 median ≤ 1.5 ms (benchmarks/mpc.py measures them against "
        "python-control and do-mpc)."
        + (f" The cascade's single run above: los RMS {sim['pointing_error_arcsec']['los']['rms']:.3g} arcsec."
           if sim and "pointing_error_arcsec" in sim else "")),
        ctx.table(["controller", "solves", "median (µs)", "p99 (µs)", "iterations (median)", "failed", "fallback steps",
                   "QP rebuilds", "los RMS (arcsec)", "los max (arcsec)"], rows,
                  "MPC per-step solve statistics and its pointing error", num_cols=range(1, 10)),
    ]
    blocks += ctx.figures([("mpc_timing.png", "Histogram of the MPC solve time per step (µs, log scale) over the "
                            "closed-loop run, median and p99 in the legend.")])
    return blocks


# --------------------------------------------------------------------------------------
# HTML page
# --------------------------------------------------------------------------------------
_CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1c2430;background:#f6f7f9}
header{background:#16324f;color:#fff;padding:18px 32px}
header h1{margin:0 0 4px;font-size:24px} header p{margin:0;opacity:.85}
nav{padding:10px 32px;background:#e8edf3;border-bottom:1px solid #cfd8e3}
nav a{margin-right:18px;color:#16324f;text-decoration:none;font-weight:600}
main{padding:8px 32px 48px;max-width:1250px}
section{background:#fff;border:1px solid #dde3ea;border-radius:6px;padding:6px 22px 18px;margin:18px 0}
h2{color:#16324f;border-bottom:2px solid #16324f;padding-bottom:4px}
table{border-collapse:collapse;margin:14px 0;font-size:13.5px}
caption{caption-side:top;text-align:left;padding:4px 0;color:#33414f}
th,td{border:1px solid #cfd6de;padding:3px 8px;vertical-align:top}
th{background:#eef2f6;text-align:left}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.group td{background:#f3f5f8;font-weight:600;font-family:monospace}
table.params{width:100%;table-layout:fixed}
table.params td{overflow-wrap:anywhere}
table.params td.num{white-space:normal;text-align:left;font-family:monospace;font-size:12.5px}
table.params td:first-child{font-family:monospace}
table.params td:last-child{color:#48566a;font-size:12.5px}
table.params col.k{width:22%} table.params col.v{width:16%} table.params col.u{width:8%}
table.params col.d{width:24%} table.params col.s{width:30%}
figure{display:inline-block;margin:12px 16px 12px 0;width:calc(50% - 18px);min-width:420px;vertical-align:top}
figure.wide{width:calc(100% - 18px)}
figure img{width:100%;border:1px solid #e1e5ea}
figcaption{font-size:13px;color:#33414f}
pre{background:#f3f5f8;padding:8px;overflow-x:auto;font-size:12px}
.missing li{color:#6b7785}
"""


def render_html(title: str, subtitle: str, sections: list[tuple[str, str, list[str]]], notes: list[str]) -> str:
    """The whole page: ``sections`` is ``[(id, title, blocks)]``; ``notes`` list what is left out."""
    nav = "".join(f'<a href="#{k}">{html.escape(t)}</a>' for k, t, _ in sections)
    body = "".join(
        f'<section id="{k}"><h2>{html.escape(t)}</h2>{"".join(b)}</section>' for k, t, b in sections
    )
    if notes:
        body += '<section id="not-included" class="missing"><h2>Not in this report</h2><ul>'
        body += "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul></section>"
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{html.escape(title)}</h1><p>{html.escape(subtitle)}</p></header>"
        f"<nav>{nav}</nav><main>{body}</main></body></html>\n"
    )


# --------------------------------------------------------------------------------------
# running the jobs
# --------------------------------------------------------------------------------------
def _needs(*sections: str) -> Callable[[Design], str | None]:
    def check(d: Design) -> str | None:
        missing = []
        for sec in sections:
            obj: Any = d
            for part in sec.split("."):
                obj = getattr(obj, part, None)
                if obj is None:
                    break
            if obj is None:
                missing.append(f"[{sec}]")
        return f"no {', '.join(missing)} in the design" if missing else None

    return check


def _sim_files(name: str) -> Callable[[], list[str]]:
    def files() -> list[str]:
        from . import simulate

        return list(getattr(simulate, name, []))

    return files


def _cli_files(*consts: str) -> Callable[[], list[str]]:
    def files() -> list[str]:
        from . import cli

        for c in consts:
            v = getattr(cli, c, None)
            if isinstance(v, list | tuple):
                return list(v)
        return []

    return files


def _reference_applies(d: Design) -> str | None:
    if d.drive is None:
        return "no [drive] in the design"
    if d.study is None and getattr(d, "target", None) is None:
        return "no [study] grid and no [target] in the design"
    return None


job("disturbances", files=_cli_files("DISTURBANCE_FILES", "DISTURBANCES_FILES"), applies=_needs("study"))
job("reference", files=_cli_files("REFERENCE_GRID_FILES", "REFERENCE_FILES"), applies=_reference_applies)
job("models", files=_cli_files("MODELS_FILES"), applies=_needs("drive", "study"))
job("design", files=_cli_files("DESIGN_FILES"), applies=_needs("drive", "controller.cascade"))
job("simulate", files=_sim_files("SINGLE_FILES"), applies=_needs("drive"))
job("simulate:grid", files=_sim_files("GRID_FILES"), applies=_needs("drive", "study"), grid=True)
#: elevations of the report's constant-vs-variable-inertia runs: up to the top of the paper's
#: grid, where J_az(el) is furthest from J_az0 (at EL 0 the two plants are the same by
#: definition), three so the figure shows the trend; ``seadrive simulate --compare-inertia``
#: itself runs 0, 30, 60 and 75 deg
REPORT_INERTIA_EL_DEG = (30.0, 60.0, 75.0)


def _job_compare_inertia(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    from . import simulate

    st = design.study
    els = tuple(e for e in REPORT_INERTIA_EL_DEG if st is None or st.el_deg.start <= e <= st.el_deg.stop)
    if not els and st is not None:
        els = (float(st.el_deg.values()[-1]),)
    return simulate.job_compare_inertia(design, folder, quiet=quiet, el_deg=els or None)


job("simulate:compare_inertia", func=_job_compare_inertia, files=_sim_files("COMPARE_FILES"),
    applies=_needs("drive", "study", "controller.cascade"))


def available_jobs() -> dict[str, Callable[..., dict[str, Any]]]:
    """``{job key: seadrive.cli.job_<command>}`` for the registered jobs whose command exists."""
    from . import cli

    out = {k: getattr(cli, f"job_{j.command}") for k, j in JOBS.items() if hasattr(cli, f"job_{j.command}")}
    out.update({k: j.func for k, j in JOBS.items() if j.func is not None})
    return out


def planned_jobs(design: Design, keys: Sequence[str] | None = None) -> tuple[list[str], list[str]]:
    """The job keys the report will run for ``design`` and notes on those it cannot."""
    avail = available_jobs()
    todo: list[str] = []
    notes: list[str] = []
    wanted = [k for s in SECTIONS for k in s.jobs] if keys is None else list(keys)
    titles = {k: s.title for s in SECTIONS for k in s.jobs}
    for k in dict.fromkeys(wanted):
        spec = JOBS[k]
        what = titles.get(k, k) + ("" if k == spec.command else f" ({k.split(':', 1)[1].replace('_', ' ')})")
        if k not in avail:
            notes.append(f"{what}: the `{spec.command}` command is not available in this version of seadrive.")
            continue
        why = spec.applies(design) if spec.applies else None
        if why:
            notes.append(f"{what}: {why}.")
            continue
        todo.append(k)
    return todo, notes


def parse_only(text: str | None, allowed: Sequence[str] | None = None) -> list[str] | None:
    """``--only`` value (comma-separated job keys) checked against :data:`JOBS`."""
    if text is None:
        return None
    from .config import DesignError

    keys = [k.strip() for k in text.split(",") if k.strip()]
    ok = list(allowed) if allowed is not None else list(JOBS)
    bad = [k for k in keys if k not in ok]
    if bad or not keys:
        raise DesignError(f"--only {text!r}: expected comma-separated job names from {', '.join(ok)}")
    return keys


def report_jobs() -> list[str]:
    """The job keys a full report runs, in order."""
    return list(dict.fromkeys(k for s in SECTIONS for k in s.jobs))


def report_files(design: Design, only: Sequence[str] | None = None) -> list[str]:
    """Every file ``seadrive report`` may write for ``design`` (what ``--force`` protects)."""
    names = [REPORT_FILE]
    for k in planned_jobs(design, only)[0]:
        f = JOBS[k].files
        names += f() if f else [f"{JOBS[k].command}.json"]
    return list(dict.fromkeys(names))


@contextlib.contextmanager
def _ticking(bar: Any, every_s: float = 1.0) -> Any:
    """Redraw ``bar`` every ``every_s`` while a long job runs, so its clock keeps moving."""
    if getattr(bar, "disable", True):
        yield
        return
    import threading

    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(every_s):
            bar.refresh()

    th = threading.Thread(target=tick, name="seadrive-progress", daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()


def _run_jobs(
    design: Design, folder: Path, todo: list[str], *, quiet: bool, echo: bool = True, desc: str = "report"
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Run the jobs ``todo``; returns ``({key: result}, [failure messages])``.

    A job that refuses the design (:class:`DesignError`) is recorded and the others still run.
    """
    from .cli import _say, progress
    from .config import DesignError

    avail = available_jobs()
    results: dict[str, dict[str, Any]] = {}
    failures: list[str] = []
    with progress(total=len(todo), quiet=quiet, desc=desc, unit="job") as bar:
        for key in todo:
            bar.set_description(f"{desc}: {key.replace(':', ' ')}")
            t0 = time.perf_counter()
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf), _ticking(bar):
                    res = avail[key](design, folder, quiet=quiet, **JOBS[key].kwargs)
            except DesignError as exc:
                failures.append(f"{key.replace(':', ' ')}: {exc}")
                bar.update(1)
                continue
            dt = time.perf_counter() - t0
            results[key] = dict(res or {})
            results[key]["_stdout"] = buf.getvalue()
            results[key]["_seconds"] = dt
            if echo and buf.getvalue():
                bar.clear()
                _say(quiet, buf.getvalue().rstrip("\n"))
            bar.update(1)
    return results, failures


def build_report(
    design: Design, folder: Path, *, quiet: bool = False, only: Sequence[str] | None = None
) -> dict[str, Any]:
    """Run every job the design supports (or the job keys ``only``) into ``folder``; write ``report.html``.

    Returns
    -------
    dict
        ``{"files": [...], "sections": [keys shown], "missing": [notes], "seconds": {job: s}}``.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("seadrive")
    except PackageNotFoundError:  # pragma: no cover (source tree without install)
        __version__ = "unknown"
    t_start = time.perf_counter()
    todo, notes = planned_jobs(design, only)
    results, failures = _run_jobs(design, folder, todo, quiet=quiet)
    notes = [f"FAILED {f}" for f in failures] + notes
    ctx = Context(design=design, folder=folder, results=results)
    shown: list[tuple[str, str, list[str]]] = []
    if failures:
        shown.append(("problems", "Problems", [
            ctx.text("These commands refused the design; their sections are missing or incomplete:"),
            "<ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in failures) + "</ul>",
        ]))
    for s in SECTIONS:
        if s.jobs and s.jobs[0] not in results:
            continue
        blocks = s.build(ctx)
        if blocks:
            shown.append((s.key, s.title, blocks))
    run_rows = [(n.replace(":", " --").replace("_", "-"), f"{r['_seconds']:.2f}",
                 ", ".join(Path(f).name for f in r.get("files", []))) for n, r in results.items()]
    if run_rows:
        blocks = [ctx.table(["command", "wall time (s)", "files written"], run_rows, "The commands run for this report",
                            num_cols=(1,))]
        for n, r in results.items():
            if r["_stdout"].strip():
                blocks.append(f"<h3>seadrive {html.escape(n)}</h3>" + ctx.pre(r["_stdout"].rstrip()))
        shown.append(("runs", "Command summaries", blocks))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    page = render_html(
        f"seadrive design review: {design.name}",
        f"{design.source} · seadrive {__version__} · {stamp}",
        shown,
        notes,
    )
    path = write_text(folder / REPORT_FILE, page)
    total = time.perf_counter() - t_start
    from .cli import _say

    _say(quiet, f"wrote {path} ({len(page) / 1e6:.1f} MB, {len(shown)} sections, {ctx._n_fig} figures, "
                f"{ctx._n_tab} tables) in {total:.1f} s")
    if failures:
        from .config import DesignError

        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise DesignError(f"{failures[0]}{more}; the report without it is in {path}")
    return {
        "files": [path],
        "sections": [k for k, _, _ in shown],
        "missing": notes,
        "seconds": {n: r["_seconds"] for n, r in results.items()},
    }


# --------------------------------------------------------------------------------------
# compare
# --------------------------------------------------------------------------------------
def _key_numbers(design: Design, folder: Path) -> dict[str, Any]:
    """The numbers ``compare`` puts side by side, from the JSON files a design's jobs wrote."""
    out: dict[str, Any] = {"name": design.name, "source": design.source}
    p = folder / "disturbances.json"
    if p.exists():
        doc = json.loads(p.read_text())
        out["disturbances"] = {
            "az_const_max_nm": float(np.max(doc["azimuth"]["constant_inertia"]["max_nm"])),
            "az_var_max_nm": float(np.max(doc["azimuth"]["variable_inertia"]["max_nm"])),
            "az_var_max_top_el_nm": float(np.max(doc["azimuth"]["variable_inertia"]["max_nm"][-1])),
            "el_max_nm": float(np.max(doc["elevation"]["max_nm"])),
            "el_mean_max_nm": float(np.max(doc["elevation"]["mean_nm"])),
        }
    p = folder / "reference.json"
    if p.exists():
        doc = json.loads(p.read_text())
        ok = np.asarray(doc["trackable"], bool)
        el = np.asarray(doc["grid"]["el_deg"], float)
        lim_p = folder / "reference_limits.json"
        lim = json.loads(lim_p.read_text()) if lim_p.exists() else {}
        tops = [t for t in (lim.get("highest_trackable_el_deg") or doc.get("highest_el_deg") or _trackable_top(el, ok))
                if t is not None]
        out["reference"] = {
            "trackable_points": int(ok.sum()),
            "grid_points": int(ok.size),
            "highest_trackable_el_min_deg": float(min(tops)) if tops else None,
            "az_accel_max_rad_s2": float(np.max(doc["azimuth"]["accel_max_rad_s2"])),
            "az_torque_max_nm": float(np.max(doc["azimuth"]["torque_max_nm"])),
        }
    p = folder / "design.json"
    if p.exists():
        doc = json.loads(p.read_text())
        out["design"] = {}
        for axis in ("azimuth", "elevation"):
            a = doc.get(axis) or {}

            def worst(key: str, fn: Callable[..., Any], a: dict[str, Any] = a) -> float | None:
                v = [x for x in a.get(key, []) if x is not None]
                return float(fn(v)) if v else None

            out["design"][axis] = {
                "schedule": a.get("schedule"),
                "gm_db_min": worst("gm_db", min),
                "pm_deg_min": worst("pm_deg", min),
                "ms_max": worst("ms", max),
                "crossover_hz_min": worst("crossover_hz", min),
            }
    p = folder / "simulate.json"
    if p.exists():
        doc = json.loads(p.read_text())
        pe = doc.get("pointing_error_arcsec", {})
        out["simulate"] = {
            "controller": doc.get("controller"),
            **{f"{k}_{st}_arcsec": pe[k].get(st) for k in ("los", "total_los") if k in pe for st in ("rms", "max")},
            **{f"torque_peak_{ax}_nm": v for ax, v in doc.get("torque_peak_nm", {}).items()},
        }
    return out


#: rows of the compare table: (label, section of compare.json, key, format)
_COMPARE_ROWS: list[tuple[str, str, str, str]] = [
    ("AZ, constant J_az: max |M| (N·m)", "disturbances", "az_const_max_nm", "{:.2f}"),
    ("AZ, variable J_az(el): max |M| (N·m)", "disturbances", "az_var_max_nm", "{:.2f}"),
    ("AZ, variable J_az(el): max |M| at the top of the grid (N·m)", "disturbances", "az_var_max_top_el_nm", "{:.2f}"),
    ("EL: max |M| (N·m)", "disturbances", "el_max_nm", "{:.2f}"),
    ("EL: largest mean |M| (N·m)", "disturbances", "el_mean_max_nm", "{:.2f}"),
    ("trackable grid points", "reference", "trackable_points", "{:d}"),
    ("lowest 'highest trackable EL' over azimuth (deg)", "reference", "highest_trackable_el_min_deg", "{:.2f}"),
    ("AZ acceleration demand, max over the grid (rad/s²)", "reference", "az_accel_max_rad_s2", "{:.3g}"),
    ("AZ torque demand, max over the grid (N·m)", "reference", "az_torque_max_nm", "{:.4g}"),
    ("AZ: smallest gain margin over EL (dB)", "design.azimuth", "gm_db_min", "{:.2f}"),
    ("AZ: smallest phase margin over EL (deg)", "design.azimuth", "pm_deg_min", "{:.1f}"),
    ("AZ: largest Ms over EL", "design.azimuth", "ms_max", "{:.3f}"),
    ("EL: smallest gain margin over EL (dB)", "design.elevation", "gm_db_min", "{:.2f}"),
    ("EL: smallest phase margin over EL (deg)", "design.elevation", "pm_deg_min", "{:.1f}"),
    ("EL: largest Ms over EL", "design.elevation", "ms_max", "{:.3f}"),
    ("controller simulated", "simulate", "controller", "{}"),
    ("drive LOS error RMS (arcsec)", "simulate", "los_rms_arcsec", "{:.3g}"),
    ("drive LOS error max (arcsec)", "simulate", "los_max_arcsec", "{:.3g}"),
    ("total LOS error RMS (arcsec)", "simulate", "total_los_rms_arcsec", "{:.3g}"),
    ("total LOS error max (arcsec)", "simulate", "total_los_max_arcsec", "{:.3g}"),
    ("AZ peak torque (N·m)", "simulate", "torque_peak_azimuth_nm", "{:.4g}"),
    ("EL peak torque (N·m)", "simulate", "torque_peak_elevation_nm", "{:.4g}"),
]


def _compare_cell(n: dict[str, Any], where: str, key: str, fmt: str) -> str | None:
    d: Any = n
    for part in where.split("."):
        d = d.get(part) if isinstance(d, dict) else None
    v = d.get(key) if isinstance(d, dict) else None
    if v is None:
        return None
    try:
        return fmt.format(v)
    except (ValueError, TypeError):
        return str(v)


def build_compare(
    designs: Sequence[Design], folder: Path, *, quiet: bool = False, only: Sequence[str] | None = None
) -> dict[str, Any]:
    """Run each design's jobs into ``folder/<name>/`` and write ``compare.html`` and ``compare.json``.

    Parameters
    ----------
    designs
        Two or more validated designs (distinct names).
    folder
        Output folder; each design's results go to a subfolder named after it.
    """
    from .cli import _say, progress

    numbers, subs = [], []
    for d in designs:
        sub = folder / d.name
        sub.mkdir(parents=True, exist_ok=True)
        subs.append(sub)
    failures = []
    with progress(total=len(designs), quiet=quiet, desc="compare", unit="design") as bar:
        for d, sub in zip(designs, subs, strict=True):
            bar.set_description(f"compare: {d.name}")
            todo, _ = planned_jobs(d, COMPARE_JOBS if only is None else only)
            _, fails = _run_jobs(d, sub, todo, quiet=True, echo=False, desc=d.name)
            failures += [f"{d.name}: {f}" for f in fails]
            bar.update(1)
    for d, sub in zip(designs, subs, strict=True):
        numbers.append(_key_numbers(d, sub))

    ctx = Context(design=designs[0], folder=folder)
    names = [d.name for d in designs]
    sections: list[tuple[str, str, list[str]]] = []
    # parameters that differ
    params = [{k: _value_text(v) for k, v, _, _, _ in parameter_rows(d)} for d in designs]
    units = {k: u for k, _, u, _, _ in parameter_rows(designs[0])}
    keys = sorted(set().union(*params))
    diff = [
        (k, units.get(k, "") or "—", *[p.get(k, "(absent)") for p in params])
        for k in keys
        if len({p.get(k, "(absent)") for p in params}) > 1
    ]
    sections.append(("parameters", "Parameters that differ", [
        ctx.table(["key", "unit", *names], diff, "Design parameters whose values differ between the designs",
                  num_cols=range(2, 2 + len(names)), cls="params")
        if diff else ctx.text("The designs have identical parameters.")
    ]))
    rows = []
    for label, where, key, fmt in _COMPARE_ROWS:
        cells = [_compare_cell(n, where, key, fmt) for n in numbers]
        if any(c is not None for c in cells):
            rows.append((label, *cells))
    if rows:
        sections.append(("key-numbers", "Key numbers", [ctx.table(
            ["quantity", *names], rows, "Key numbers of each design (from the JSON files of its commands)",
            num_cols=range(1, 1 + len(names)))]))
    figs = []
    if any("design" in n for n in numbers):
        figs.append(ctx.figure(_compare_margins_figure(designs, subs), "Gain margin (dB), phase margin (deg) and "
                               "Ms of the position loop against grid elevation (deg) for each design (azimuth solid, "
                               "elevation dashed), on the variable-J plant, from each design.json.", wide=True))
    if any("simulate" in n for n in numbers):
        figs.append(ctx.figure(_compare_error_figure(numbers), "Drive line-of-sight error RMS and max (arcsec, log "
                               "scale) and peak motor torque per axis (N·m) of each design's single closed-loop run.",
                               wide=True))
    if figs:
        sections.append(("figures", "Margins, pointing error and torque", figs))
    if all("disturbances" in n for n in numbers):
        blocks = []
        blocks.append(ctx.figure(_compare_disturbance_figure(designs, subs), "Azimuth (variable J_az) and elevation "
                                 "max |M| (N·m) of each design: azimuth against target elevation (deg), elevation "
                                 "against target azimuth (deg), maxima over the other grid coordinate."))
        sections.append(("disturbances", "Disturbance torques", blocks))
    page = render_html("seadrive comparison: " + " vs ".join(names), " · ".join(d.source for d in designs), sections,
                       [f"FAILED {f}" for f in failures])
    files = [write_text(folder / COMPARE_FILE, page),
             write_json(folder / "compare.json", {"designs": numbers, "failures": failures})]
    _say(quiet, f"wrote {files[0]} and {files[1]}")
    if failures:
        from .config import DesignError

        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise DesignError(f"{failures[0]}{more}; the comparison without it is in {files[0]}")
    return {"files": files, "numbers": numbers}


COMPARE_JOBS = ("disturbances", "reference", "design", "simulate:compare")
job("simulate:compare", files=_sim_files("SINGLE_FILES"), applies=_needs("drive"), limits=False)


def _compare_margins_figure(designs: Sequence[Design], subs: Sequence[Path]) -> Any:
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    for k, (d, sub) in enumerate(zip(designs, subs, strict=True)):
        p = sub / "design.json"
        if not p.exists():
            continue
        doc = json.loads(p.read_text())
        for axis, ls in (("azimuth", "-"), ("elevation", "--")):
            a = doc.get(axis) or {}
            for ax, key in zip(axs, ("gm_db", "pm_deg", "ms"), strict=True):
                v = [np.nan if x is None else x for x in a.get(key, [])]
                if v:
                    ax.plot(a["el_deg"], v, ls, marker="o", ms=2.5, color=f"C{k}", label=f"{d.name} {axis}")
        spec = _axis_spec(d)
        for ax, key in zip(axs, ("gm_db", "pm_deg", "ms"), strict=True):
            if key in spec and k == 0:
                ax.axhline(spec[key], color="r", ls=":", lw=1, label="spec")
    for ax, lab in zip(axs, ("gain margin (dB)", "phase margin (deg)", "Ms"), strict=True):
        ax.set(xlabel="elevation (deg)", ylabel=lab)
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.suptitle("Position-loop margins over elevation")
    fig.tight_layout()
    return fig


def _compare_error_figure(numbers: Sequence[dict[str, Any]]) -> Any:
    import matplotlib.pyplot as plt

    names = [n["name"] for n in numbers]
    x = np.arange(len(names))
    sims = [n.get("simulate", {}) for n in numbers]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    for off, key, lab in ((-0.2, "los_rms_arcsec", "los RMS"), (0.2, "los_max_arcsec", "los max")):
        a1.bar(x + off, [s.get(key) or np.nan for s in sims], width=0.38, label=lab)
    a1.set_yscale("log")
    a1.set(ylabel="drive LOS error (arcsec)", title="Pointing error (single run)")
    for off, key, lab in ((-0.2, "torque_peak_azimuth_nm", "azimuth"), (0.2, "torque_peak_elevation_nm", "elevation")):
        a2.bar(x + off, [s.get(key) or np.nan for s in sims], width=0.38, label=lab)
    a2.set(ylabel="peak motor torque (N·m)", title="Peak torque (single run)")
    for a in (a1, a2):
        a.set_xticks(x, names, fontsize=8)
        a.grid(alpha=0.3, axis="y", which="both")
        a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _compare_disturbance_figure(designs: Sequence[Design], subs: Sequence[Path]) -> Any:
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for d, sub in zip(designs, subs, strict=True):
        doc = json.loads((sub / "disturbances.json").read_text())
        el = doc["grid"]["el_deg"]
        az = doc["grid"]["az_deg"]
        a1.plot(el, np.max(doc["azimuth"]["variable_inertia"]["max_nm"], axis=1), "o-", ms=3, label=d.name)
        a2.plot(az, np.max(doc["elevation"]["max_nm"], axis=0), "o-", ms=3, label=d.name)
    a1.set(xlabel="target elevation (deg)", ylabel="max |M| (N·m)", title="Azimuth axis, variable J_az(el)")
    a2.set(xlabel="grid azimuth (deg)", ylabel="max |M| (N·m)", title="Elevation axis")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    return fig
