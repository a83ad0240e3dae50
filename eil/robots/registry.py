"""Backend registry: ``make_robot("sim", ...)``. Backends register themselves on import;
this module only knows which module to import for a name, never imports one statically."""

from __future__ import annotations

import importlib
from collections.abc import Callable

from eil import EilError
from eil.robots.base import Robot

_FACTORIES: dict[str, Callable[..., Robot]] = {}
# name -> module that calls register_backend(name, ...) when imported
_KNOWN_MODULES = {"sim": "eil.sim", "franka": "eil.hw"}


class UnknownRobot(EilError):
    pass


def register_backend(name: str, factory: Callable[..., Robot]) -> None:
    _FACTORIES[name] = factory


def available_robots() -> list[str]:
    return sorted(set(_FACTORIES) | set(_KNOWN_MODULES))


def make_robot(name: str, **kwargs) -> Robot:
    """A new, unconnected robot of backend ``name``."""
    if name not in _FACTORIES and name in _KNOWN_MODULES:
        importlib.import_module(_KNOWN_MODULES[name])
    if name not in _FACTORIES:
        raise UnknownRobot(f"unknown robot {name!r} (available: {', '.join(available_robots())})")
    return _FACTORIES[name](**kwargs)
