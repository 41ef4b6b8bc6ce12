"""Optional dependencies: the one place that imports them and says what to install when missing.

The core needs NumPy and SciPy only. Everything else (pygltflib, tqdm, pygame, PyOpenGL,
imageio, numba) belongs to an extra of ``pyproject.toml`` and is imported when first used::

    pygltflib = require("pygltflib", "export", why="glTF export")

A missing module raises :class:`~smplmocap.errors.MissingDependencyError` naming the extra:
``glTF export needs pygltflib: pip install 'smplmocap[export]'``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingDependencyError

__all__ = ["optional", "require"]


def require(module: str, extra: str, *, why: str = "", package: str | None = None) -> ModuleType:
    """Import ``module`` or raise MissingDependencyError telling to install ``smplmocap[extra]``.

    why : what needs it, for the message ("glTF export"); package : the name on PyPI when it
    differs from the module's (``OpenGL`` -> ``PyOpenGL``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        name = package or module.split(".")[0]
        what = f"{why} needs {name}" if why else f"{name} is not installed"
        raise MissingDependencyError(f"{what}: pip install 'smplmocap[{extra}]'") from exc


def optional(module: str) -> ModuleType | None:
    """``module`` if it can be imported, else None: for niceties such as progress bars."""
    try:
        return importlib.import_module(module)
    except ImportError:
        return None
