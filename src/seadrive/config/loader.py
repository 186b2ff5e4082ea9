"""Reading design files: TOML, ``[design] base`` inheritance, the strict typed walk over the schema."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

from .errors import DesignError
from .fields import _MISSING, _bounds_text, _check_bounds
from .files import MAX_DESIGN_BYTES, read_input_text, resolve_input
from .schema import Design

__all__ = [
    "parse_design",
    "load_design",
    "read_design_tables",
    "describe",
]


# --------------------------------------------------------------------------------------
# generic loader
# --------------------------------------------------------------------------------------
class _Missing:
    """Stands for a table that could not be built because required keys are missing (the walk
    goes on to find every missing key, then :func:`parse_design` reports them together)."""


_MISSING_TABLE = _Missing()


class _Ctx:
    def __init__(self, source: str, origins: typing.Callable[[tuple[str, ...]], str | None] | None = None):
        self.source = source
        self.missing: list[tuple[str, str, str, str]] = []  # section, key, 'key' or 'table [..]', unit
        self._origins = origins

    def fail(self, section: str, key: str | None, msg: str) -> typing.NoReturn:
        if not section and key is None and msg.startswith("["):  # a cross-section check names its key
            raise DesignError(f"{self.source}: {msg}")
        where = f"[{section}]" if section else "(top level)"
        if key is not None:
            where += f" {key}"
        sep = " " if msg.startswith("= ") else ": "
        raise DesignError(f"{self.source}: {where}{sep}{msg}{self.from_base(section, key, msg)}")

    def from_base(self, section: str, key: str | None, msg: str) -> str:
        """``" (... from the base file X)"`` for the keys of ``section`` named in ``msg`` (or
        ``key``) whose value this file inherited from a ``[design] base`` file."""
        if self._origins is None:
            return ""
        sec = tuple(section.split(".")) if section else ()
        named = [key.split("[")[0]] if key is not None else []
        named += [w for w in re.findall(r"([A-Za-z_][A-Za-z0-9_]*) =", msg) if w not in named]
        notes = []
        for name in named:
            origin = self._origins((*sec, name))
            if origin is not None:
                notes.append(f"{name} is inherited from the base file {origin}")
        return f" ({'; '.join(notes)})" if notes else ""


def _fmt(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, str):
        return repr(value)
    return repr(value)


_INT64 = (-(2**63), 2**63 - 1)


def _short(value: Any) -> str:
    """``repr`` of a value, a long one cut (a 400-digit integer in a message is noise)."""
    r = repr(value)
    return r if len(r) <= 40 else f"{r[:20]}...({len(r)} characters)"


def _check_int_bounds(v: int, md: Any) -> bool:
    """Bounds of an integer key, compared exactly (no float conversion, which overflows)."""
    for key, ok in (("gt", lambda b: v > b), ("ge", lambda b: v >= b), ("lt", lambda b: v < b), ("le", lambda b: v <= b)):
        if md.get(key) is not None and not ok(md[key]):
            return False
    return True


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _convert_union(ctx: _Ctx, section: str, key: str, args: tuple, value: Any, md: Any) -> Any:
    """A value of ``X | None`` or of a union: ``None`` as is, else the first form it converts to."""
    non_none = [a for a in args if a is not type(None)]
    if value is None:
        return None
    if len(non_none) == 1:
        return _convert(ctx, section, key, non_none[0], value, md)
    for a in non_none:
        try:
            return _convert(ctx, section, key, a, value, md)
        except DesignError:
            pass
    ctx.fail(section, key, f"got {_fmt(value)}, which matches none of the accepted forms")


def _convert_tuple(ctx: _Ctx, section: str, key: str, args: tuple, value: Any, md: Any, unit_txt: str) -> tuple:
    """A TOML list as ``tuple[X, ...]`` (any length) or a fixed-length ``tuple[X, Y, ...]``."""
    if not isinstance(value, list):
        ctx.fail(section, key, f"= {_fmt(value)}: expected a list")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(
            _convert(ctx, section, f"{key}[{i}]", args[0], v, md) for i, v in enumerate(value)
        )
    if len(value) != len(args):
        ctx.fail(section, key, f"= {_fmt(value)}: expected a list of {len(args)} values{unit_txt}")
    return tuple(
        _convert(ctx, section, f"{key}[{i}]", a, v, md) for i, (a, v) in enumerate(zip(args, value, strict=True))
    )


def _convert(ctx: _Ctx, section: str, key: str, tp: Any, value: Any, md: Any) -> Any:
    """Convert one TOML value to the annotated type, or fail with a clear message."""
    unit = md.get("unit", "") if md else ""
    unit_txt = f" ({unit})" if unit else ""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)

    # Optional / union with None
    if origin in (typing.Union, types.UnionType):
        return _convert_union(ctx, section, key, args, value, md)

    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            ctx.fail(section, key, f"expected a table [{section + '.' if section else ''}{key}], got {_fmt(value)}")
        return _build(ctx, tp, value, f"{section}.{key}" if section else key)

    if origin is Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            ctx.fail(section, key, f"= {_fmt(value)}: expected one of {choices}")
        return value

    if tp is bool:
        if not isinstance(value, bool):
            ctx.fail(section, key, f"= {_fmt(value)}: expected true or false")
        return value

    if tp is float:
        if not _is_number(value):
            ctx.fail(section, key, f"= {_fmt(value)}: expected a number{unit_txt}")
        try:
            x = float(value)
        except OverflowError:  # an integer of hundreds of digits
            x = math.inf
        if md and not _check_bounds(x, md):
            b = _bounds_text(md)
            ctx.fail(section, key, f"= {_short(value)}: expected a finite number {b}{unit_txt}".replace("  ", " "))
        return x

    if tp is int:
        if not isinstance(value, int) or isinstance(value, bool):
            ctx.fail(section, key, f"= {_fmt(value)}: expected a whole number{unit_txt}")
        if not _INT64[0] <= value <= _INT64[1] or (md and not _check_int_bounds(value, md)):
            b = " and ".join(x for x in (_bounds_text(md) if md else "", "within 64 bits") if x)
            ctx.fail(section, key, f"= {_short(value)}: expected a whole number {b}{unit_txt}")
        return value

    if tp is str:
        if not isinstance(value, str):
            ctx.fail(section, key, f"= {_fmt(value)}: expected a string")
        return value

    if origin is tuple:
        return _convert_tuple(ctx, section, key, args, value, md, unit_txt)

    if origin is dict:
        # dict[str, Dataclass]: a table of named sub-tables
        if not isinstance(value, dict):
            ctx.fail(section, key, f"= {_fmt(value)}: expected a table")
        vt = args[1]
        return {
            k: _convert(ctx, f"{section}.{key}" if section else key, k, vt, v, md)
            for k, v in value.items()
        }

    raise TypeError(f"config: unsupported annotation {tp!r} for {section}.{key}")  # programming error


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _has_missing(v: Any) -> bool:
    if v is _MISSING_TABLE:
        return True
    if isinstance(v, dict):
        return any(_has_missing(x) for x in v.values())
    if isinstance(v, tuple):
        return any(_has_missing(x) for x in v)
    return False


def _build(ctx: _Ctx, cls: type, table: dict[str, Any], section: str) -> Any:
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in table if k not in fields]
    if unknown:
        known = ", ".join(sorted(fields)) or "none"
        more = f" (and {', '.join(map(str, unknown[1:]))})" if len(unknown) > 1 else ""
        ctx.fail(section, unknown[0], f"unknown key{more} (keys accepted here: {known})")
    kwargs: dict[str, Any] = {}
    missing = False
    for name, f in fields.items():
        if name in table:
            kwargs[name] = _convert(ctx, section, name, hints[name], table[name], f.metadata)
            missing = missing or _has_missing(kwargs[name])
        elif f.default is _MISSING and f.default_factory is _MISSING:
            tp = hints[name]
            what = f"table [{section + '.' if section else ''}{name}]" if dataclasses.is_dataclass(tp) else "key"
            unit = f.metadata.get("unit", "")
            ctx.missing.append((section, name, what, f" ({unit})" if unit else ""))
            missing = True
    if missing:  # reported with every other missing key at the end of the walk
        return _MISSING_TABLE
    try:
        obj = cls(**kwargs)
    except DesignError as exc:
        ctx.fail(section, None, str(exc))
    check = getattr(obj, "_check", None)
    if check is not None:
        try:
            check()
        except DesignError as exc:
            ctx.fail(section, None, str(exc))
    return obj


def parse_design(
    table: dict[str, Any],
    source: str = "<string>",
    origins: typing.Callable[[tuple[str, ...]], str | None] | None = None,
) -> Design:
    """Validate a parsed TOML table into a :class:`Design`.

    Parameters
    ----------
    table
        The TOML document as a dict.
    source
        File name used in error messages.
    origins
        ``origins(key path)``: the base file a value was inherited from (``None``: this
        file's own); messages about inherited values say so.

    Raises
    ------
    DesignError
        One line naming ``source``, the key and what was expected; every missing required
        key at once.
    """
    ctx = _Ctx(source, origins)
    if "source" in table:
        ctx.fail("", "source", "unknown key")
    d = _build(ctx, Design, table, "")
    if len(ctx.missing) == 1:
        section, name, what, unit = ctx.missing[0]
        ctx.fail(section, name, f"missing required {what}{unit}")
    if ctx.missing:
        items = [(f"[{sec}] {name}" if sec else name) + unit if what == "key" else what for sec, name, what, unit in ctx.missing]
        raise DesignError(f"{source}: missing required keys and tables ({len(items)}): {', '.join(items)}")
    return dataclasses.replace(d, source=source)


def load_design(path: str | Path) -> Design:
    """Read and validate a design file.

    Parameters
    ----------
    path
        Path of a TOML design file.

    Raises
    ------
    DesignError
        When the file is missing, is not a regular file of at most
        :data:`~seadrive.config.files.MAX_DESIGN_BYTES`, is not valid UTF-8 TOML, or does not
        validate.
    """
    p = Path(path)
    table, files, raws = _read_chain(p)

    def origin(keys: tuple[str, ...]) -> str | None:
        for f, raw in zip(files, raws, strict=True):
            d: Any = raw
            for k in keys:
                d = d.get(k, _MISSING) if isinstance(d, dict) else _MISSING
            if d is not _MISSING:
                return None if f is files[0] else str(f)
        return None

    return parse_design(table, str(p), origin if len(files) > 1 else None)


def _read_toml(p: Path) -> dict[str, Any]:
    text = read_input_text(p, "design file", MAX_DESIGN_BYTES)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"{p}: not valid TOML: {exc}") from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_design_tables(path: str | Path) -> tuple[dict[str, Any], list[Path]]:
    """The TOML tables of a design file with its ``[design] base`` chain merged in.

    A design may extend another: ``[design] base = "tushev2015.toml"`` (relative to the
    file) takes every table of the base and lets this file's tables override it key by key
    (sub-tables merge, values replace). The base's ``name`` and ``description`` are not
    inherited (the name defaults to this file's stem).

    Returns
    -------
    table, files
        The merged table and the files read, this one first.
    """
    table, files, _ = _read_chain(Path(path))
    return table, files


def _read_chain(p: Path) -> tuple[dict[str, Any], list[Path], list[dict[str, Any]]]:
    """:func:`read_design_tables` and the raw table of each file (for the origin of a value)."""
    files = [p]
    table = _read_toml(p)
    raws = [table]
    while True:
        meta = table.get("design", {})
        base = meta.get("base") if isinstance(meta, dict) else None
        if base is None:
            return table, files, raws
        if not isinstance(base, str) or not base or "\0" in base:
            raise DesignError(f"{files[-1]}: [design] base = {base!r}: expected the path of a design file (string)")
        try:
            bp = resolve_input(files[-1].parent / base)
            if any(bp == resolve_input(f) for f in files):
                raise DesignError(f"{files[-1]}: [design] base = {base!r}: the bases form a cycle")
            parent = _read_toml(bp)
        except DesignError as exc:
            msg = str(exc)
            if msg.startswith(f"{files[-1]}: [design] base"):
                raise
            raise DesignError(f"{files[-1]}: [design] base = {base!r}: {msg}") from None
        raws.append(parent)
        pmeta = dict(parent.get("design", {})) if isinstance(parent.get("design", {}), dict) else {}
        for k in ("name", "description", "base"):
            pmeta.pop(k, None)
        # keep walking up the chain with the parent's own base
        if isinstance(parent.get("design"), dict) and "base" in parent["design"]:
            pmeta["base"] = parent["design"]["base"]
        parent = {**parent, "design": pmeta}
        child_meta = {k: v for k, v in meta.items() if k != "base"}
        merged = _merge(parent, {**table, "design": child_meta})
        merged["design"] = {**pmeta, **child_meta}
        files.append(bp)
        table = merged


def describe(obj: Any, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """Flatten a design (or section) into ``(key, value, unit, doc)`` rows for reports.

    Parameters
    ----------
    obj
        A :class:`~seadrive.config.schema.Design` or one of its sections.
    prefix
        Key prefix of the rows (``"mount."``), empty at the top.

    Returns
    -------
    list of (str, object, str, str)
        Dotted key, value, unit, description."""
    rows: list[tuple[str, Any, str, str]] = []
    for f in dataclasses.fields(obj):
        if not f.init or f.name == "source":
            continue
        v = getattr(obj, f.name)
        key = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(v):
            rows.extend(describe(v, key))
        elif isinstance(v, dict):
            for k, sub in v.items():
                if dataclasses.is_dataclass(sub):
                    rows.extend(describe(sub, f"{key}.{k}"))
                else:
                    rows.append((f"{key}.{k}", sub, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
        else:
            rows.append((key, v, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows
