"""The controllers seadrive knows by name, and the one call that makes them: ``make_controller``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..config.errors import DesignError
from ..config.schema import Design
from .base import Controller
from .cascade.runtime import CASCADES

__all__ = [
    "register",
    "available_controllers",
    "make_controller",
]


def _mpc(design: Design, **options: Any) -> Controller:
    from .mpc.linear import _mpc_factory  # on demand: OSQP is imported with it

    return _mpc_factory(design, **options)


def _nmpc(design: Design, **options: Any) -> Controller:
    from .mpc.nonlinear import _nmpc_factory  # on demand

    return _nmpc_factory(design, **options)


def _exported(design: Design, folder: str = "", **options: Any) -> Controller:
    from .export.sil import make_exported  # on demand: compiles the export's C

    return make_exported(design, folder, **options)


def _lqg(design: Design, **options: Any) -> Controller:
    from .lqg.runtime import make_lqg  # on demand

    return make_lqg(design, **options)


#: controllers by name: the built-in ones, plus any added with :func:`register`; a name ending in
#: ":" takes an argument (``exported:DIR``)
_REGISTRY: dict[str, Callable[..., Controller]] = {
    **CASCADES, "mpc": _mpc, "nmpc": _nmpc, "lqg": _lqg, "exported:": _exported,
}


def register(name: str) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Decorator: register a factory ``f(design, **options) -> Controller`` under ``name``.

    Parameters
    ----------
    name
        The controller's name for :func:`make_controller` (``--controller NAME``).
    """

    def deco(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        _REGISTRY[name] = factory
        return factory

    return deco


def available_controllers() -> list[str]:
    """Names :func:`make_controller` knows."""
    return sorted(_REGISTRY)


def make_controller(design: Design, name: str = "cascade", **options: Any) -> Controller:
    """The controller ``name`` for ``design`` (a registered factory).

    Parameters
    ----------
    design
        The design.
    name
        ``"cascade"`` (the design's ``[controller.cascade] schedule``), ``"cascade_constant"``,
        ``"cascade_scheduled"``, ``"lqg"``, or a name registered by another module (``"mpc"``, ...);
        ``"prefix:ARG"`` calls the factory registered as ``"prefix:"`` with ``ARG``
        (``"exported:DIR"``: an export's C controller, software in the loop).
    **options
        Passed to the factory.

    Raises
    ------
    DesignError
        For an unknown name.
    """
    key = name if ":" not in name else name.split(":", 1)[0] + ":"  # "exported:DIR": factory "exported:"
    if key not in _REGISTRY:
        known = ", ".join(sorted(_REGISTRY))
        raise DesignError(f"{design.source}: controller {name!r}: unknown (known: {known})")
    return _REGISTRY[key](design, name[len(key):], **options) if key != name else _REGISTRY[key](design, **options)
