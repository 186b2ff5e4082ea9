"""Software in the loop: an export's compiled C controller as a :class:`~seadrive.controllers.base.Controller`.

``make_controller(design, "exported:DIR")`` (and so ``seadrive simulate DESIGN --controller
exported:DIR``) reads ``DIR/controller.c``, ``controller.h`` and ``controller.json``, compiles
the C with the export's flags plus ``-fPIC`` into a fresh private temporary folder (mode 0700:
no library is ever loaded from a place another user can write), and steps it through ctypes
at every drive sample in place of the native controller. The sources themselves must be ours
and not writable by group or others (they become code that runs).
"""

from __future__ import annotations

import ctypes
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...config import Design, DesignError
from ..base import N_Y, Controller, Measurement
from . import cgen

__all__ = ["ExportedController", "make_exported"]


def _private_source(path: Path) -> str:
    """The text of ``path``, refused (DesignError) when it is not ours or group/other-writable
    (as is its folder)."""
    for p in (path.parent, path):
        try:
            st = os.stat(p)
        except OSError as exc:
            raise DesignError(f"{p}: cannot read the export ({exc.strerror}); expected a folder written by "
                              "seadrive export") from None
        if st.st_uid != os.getuid() or st.st_mode & 0o022:
            raise DesignError(f"{p}: owned by another user or writable by group/others: refusing to compile and "
                              "run code from it (expected a folder only you can write)")
    return path.read_text()


def _sources(folder: Path, doc: dict[str, Any]) -> tuple[dict[str, str], tuple[str, ...]]:
    """The export's C (relative name -> text, each checked private) and the compiler flags: the
    cascade's ``controller.c`` / ``.h``; an MPC's ``c_sources``, its headers and include folders
    (``controller.json``), OSQP's sources with their own flags' warnings allowed."""
    names = list(doc.get("c_sources", ["controller.c"]))
    incs = [str(d) for d in doc.get("c_include_dirs", ["."])]
    for n in [*names, *incs]:
        if Path(n).is_absolute() or ".." in Path(n).parts:
            raise DesignError(f"{folder / 'controller.json'}: source {n!r} outside the export folder")
    headers = [str(p.relative_to(folder)) for d in incs for p in sorted((folder / d).glob("*.h"))]
    for n in [*names, *headers]:  # every folder between the export's and the file: ours, not writable by others
        for p in Path(n).parents:
            if str(p) != ".":
                _private_source_dir(folder / p)
    sources = {n: _private_source(folder / n) for n in dict.fromkeys([*names, *headers, "controller.h"])}
    sources["sil_shim.c"] = cgen.SIL_SHIM
    cflags = cgen.CFLAGS if "c_sources" not in doc else ("-std=c99", "-O2", *(f"-I{d}" for d in incs))
    return sources, cflags


def _private_source_dir(path: Path) -> None:
    st = os.stat(path)
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise DesignError(f"{path}: owned by another user or writable by group/others: refusing to compile and "
                          "run code from it (expected a folder only you can write)")


class ExportedController(Controller):
    """The C controller of an export folder, compiled privately and stepped through ctypes.

    Parameters
    ----------
    folder
        An export folder (``seadrive export``): ``controller.c``, ``controller.h``,
        ``controller.json``.
    design
        The design it runs in (checked: the drive period must be the export's).

    Attributes
    ----------
    name
        ``"exported"``.
    dt
        The export's sample period (s).
    info
        ``controller.json``'s design, controller and format.
    """

    name = "exported"

    def __init__(self, folder: str | Path, design: Design | None = None) -> None:
        folder = Path(folder).expanduser()
        doc_text = _private_source(folder / "controller.json")
        try:
            doc: dict[str, Any] = json.loads(doc_text)
            self.dt = float(doc["sample_time_s"])
        except (ValueError, KeyError, TypeError) as exc:
            raise DesignError(f"{folder / 'controller.json'}: not an export's description ({exc})") from None
        if len(doc.get("inputs", ())) != N_Y:
            raise DesignError(f"{folder / 'controller.json'}: expected {N_Y} inputs, got {len(doc.get('inputs', ()))}")
        self.info = {k: doc.get(k) for k in ("format", "design", "controller", "schedule")}
        self.folder = folder
        sources, cflags = _sources(folder, doc)
        try:
            self._tmp, so = cgen.compile_private(sources, shared=True, output="libseadrive_sil.so", cflags=cflags)
            self._lib = cgen.load_library(so)
        except RuntimeError as exc:
            raise DesignError(f"{folder}: the exported controller does not build: {exc}") from None
        self._lib.seadrive_sil_size.restype = ctypes.c_ulong
        self._lib.seadrive_sil_size.argtypes = []
        self._state = ctypes.create_string_buffer(int(self._lib.seadrive_sil_size()))
        self._init = self._lib.seadrive_ctl_init
        self._init.argtypes = [ctypes.c_void_p]
        self._init.restype = None
        self._step = self._lib.seadrive_sil_step
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._step.restype = ctypes.c_int
        self._y = np.zeros(N_Y)
        self._u = np.zeros(2)
        self._py, self._pu = self._y.ctypes.data, self._u.ctypes.data
        self._ps = ctypes.addressof(self._state)
        if design is not None:
            drv = design.require("drive")
            if abs(drv.azimuth.sample_rate_hz * self.dt - 1.0) > 1e-9:
                raise DesignError(f"{design.source}: [drive.azimuth] sample_rate_hz = {drv.azimuth.sample_rate_hz:g}: "
                                  f"the export in {folder} runs at {1 / self.dt:g} Hz")
        self.reset()

    def reset(self) -> None:
        self._init(self._ps)

    def step(self, m: Measurement) -> NDArray[np.float64]:
        y = self._y
        y[0:2] = m.angle
        y[2:5] = m.gyro
        y[5:7] = m.ref_angle
        y[7:9] = m.ref_rate
        y[9:11] = m.ref_accel
        rc = self._step(self._ps, self._py, self._pu)
        if rc != 0:
            raise RuntimeError(f"exported controller ({self.folder}): step returned {rc}")
        return self._u.copy()

    def step_vector(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """One sample from the ``y`` vector of :data:`~seadrive.controllers.base.Y_LAYOUT` (SI)."""
        self._y[:] = y
        rc = self._step(self._ps, self._py, self._pu)
        if rc != 0:
            raise RuntimeError(f"exported controller ({self.folder}): step returned {rc}")
        return self._u.copy()


def make_exported(design: Design, folder: str = "", **_: Any) -> ExportedController:
    """Registry entry ``exported:DIR``: the C controller of the export in ``DIR``.

    Parameters
    ----------
    design
        The design it runs in.
    folder
        The export folder (``DIR``).
    """
    if not folder:
        raise DesignError(f"{design.source}: controller 'exported:': expected exported:DIR, DIR an export folder")
    return ExportedController(folder, design)
