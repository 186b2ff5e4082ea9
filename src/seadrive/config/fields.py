"""Declaring design-file keys: ``param`` (unit, bounds, doc) and the value checks the loader applies."""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from dataclasses import field
from datetime import datetime
from typing import Any

from .errors import DesignError

__all__ = [
    "param",
]


# --------------------------------------------------------------------------------------
# field helper
# --------------------------------------------------------------------------------------
_MISSING = dataclasses.MISSING


def param(
    default: Any = _MISSING,
    *,
    unit: str = "",
    doc: str = "",
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    factory: Any = _MISSING,
) -> Any:
    """Declare a design-file field with its unit, description and bounds.

    Parameters
    ----------
    default
        Default value; omit for a required key.
    unit
        Unit as printed in messages and in the report (``""`` for dimensionless).
    doc
        One-line description.
    gt, ge, lt, le
        Bounds on a number (or on every element of a list of numbers).
    factory
        Default factory for mutable or composite defaults (sub-sections).
    """
    md = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le}
    if factory is not _MISSING:
        return field(default_factory=factory, metadata=md)
    if default is _MISSING:
        return field(metadata=md)
    return field(default=default, metadata=md)


def _bounds_text(md: typing.Mapping[str, Any]) -> str:
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if md.get(key) is not None:
            parts.append(f"{sym} {md[key]:g}")
    return " and ".join(parts)


def _check_bounds(x: float, md: typing.Mapping[str, Any]) -> bool:
    if not math.isfinite(x):
        return False
    if md.get("gt") is not None and not x > md["gt"]:
        return False
    if md.get("ge") is not None and not x >= md["ge"]:
        return False
    if md.get("lt") is not None and not x < md["lt"]:
        return False
    if md.get("le") is not None and not x <= md["le"]:
        return False
    return True


# --------------------------------------------------------------------------------------
# time
# --------------------------------------------------------------------------------------
_ISO = re.compile(r"^\s*(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)\s*(?:Z|UTC|\+00:00)?\s*$")


def parse_utc(text: str) -> tuple[int, int, int, int, int, float]:
    """Parse an ISO 8601 UTC time ``YYYY-MM-DDTHH:MM:SS[.fff][Z]``; raise :class:`DesignError`."""
    m = _ISO.match(text)
    if not m:
        raise DesignError(f"utc = {text!r}: expected an ISO 8601 UTC time like '2019-12-09T16:30:00Z'")
    y, mo, d, hh, mm = (int(m.group(i)) for i in range(1, 6))
    sec = float(m.group(6))
    try:
        datetime(y, mo, d, hh, mm, int(sec))
    except ValueError as exc:
        raise DesignError(f"utc = {text!r}: not a valid date/time ({exc})") from None
    return y, mo, d, hh, mm, sec


def folder_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be one folder name (``None`` when it can): results go to
    ``results/<name>/``, so a name must stay one path component."""
    if name in ("", ".", ".."):
        return "not a folder name"
    bad = next((c for c in name if c in "/\\" or ord(c) < 32 or ord(c) == 127), None)
    if bad is not None:
        return f"contains {bad!r}"
    if len(name.encode("utf-8", "surrogatepass")) > 255:
        return "longer than 255 bytes"
    return None


def check_schedule_grid(el_grid_deg: tuple[float, ...]) -> None:
    """A controller's gain-schedule grid ``el_grid_deg`` (deg): elevations within [0, 90] deg,
    strictly increasing; else :class:`DesignError` naming the key."""
    if any(not 0 <= e <= 90 for e in el_grid_deg):
        raise DesignError("el_grid_deg: expected elevations within [0, 90] deg")
    if any(b <= a for a, b in zip(el_grid_deg, el_grid_deg[1:], strict=False)):
        raise DesignError("el_grid_deg: expected strictly increasing elevations")
