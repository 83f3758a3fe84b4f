"""Make ``vpaccel.kernels`` importable when ``vpaccel`` is imported from a source checkout.

An installed vpaccel holds its Warp device code in the subpackage ``vpaccel/kernels/``
(``pyproject.toml`` maps the checkout's top-level ``kernels/`` folder there). When the
checkout itself is first on ``sys.path`` (``python -m pytest`` or ``python -c ...`` run from
the clone's root puts the current folder first), ``import vpaccel`` finds the source
folder ``vpaccel/``, which has no ``kernels/`` inside, and every Warp-backed module would fail
on ``from .kernels import ...``. :func:`install` adds a meta-path finder for exactly the one
name ``vpaccel.kernels`` that points at the sibling ``kernels/`` folder, so the checkout
behaves as the installed package does. It adds nothing else to the import system: no
top-level ``kernels`` module becomes importable, and an installed package (whose
``vpaccel/kernels/`` exists) is left alone.

This module imports only the standard library; it runs at the top of ``vpaccel/__init__``.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from pathlib import Path

__all__ = ["install", "source_kernels"]

_NAME = "vpaccel.kernels"


def source_kernels(package_dir: str | Path) -> Path | None:
    """The checkout's ``kernels/`` folder beside ``package_dir``, or None when the package
    is an installed one (it has its own ``kernels/``) or the folder is not vpaccel's."""
    pkg = Path(package_dir)
    if (pkg / "kernels" / "__init__.py").is_file():
        return None
    cand = pkg.parent / "kernels"
    # The checkout's pyproject names the project: a stray `kernels/` elsewhere is not ours.
    pyproject = pkg.parent / "pyproject.toml"
    if not (cand / "__init__.py").is_file() or not pyproject.is_file():
        return None
    try:
        text = pyproject.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    return cand if 'name = "vpaccel"' in text else None


class _KernelsFinder(importlib.abc.MetaPathFinder):
    """Finds ``vpaccel.kernels`` (only that name) in a checkout's ``kernels/`` folder; its
    submodules are then found through the package's ``__path__`` as usual."""

    def __init__(self, folder: Path):
        self.folder = folder

    def find_spec(self, fullname, path=None, target=None):
        if fullname != _NAME:
            return None
        return importlib.util.spec_from_file_location(
            _NAME, self.folder / "__init__.py", submodule_search_locations=[str(self.folder)])

    def __eq__(self, other):  # one finder per folder, however often vpaccel is reloaded
        return isinstance(other, _KernelsFinder) and other.folder == self.folder

    def __hash__(self):
        return hash(self.folder)


def install(package_dir: str | Path) -> bool:
    """Register the finder when ``package_dir`` is a checkout's ``vpaccel/`` folder.

    Returns True when the finder is (now or already) in place, False for an installed
    package, where nothing is needed.
    """
    folder = source_kernels(package_dir)
    if folder is None:
        return False
    finder = _KernelsFinder(folder.resolve())
    if finder not in sys.meta_path:
        # First: an editable install's own finder (appended at the end) maps the same name to
        # the same folder, but a regular install's site-packages copy must not win over the
        # checkout that shadows it.
        sys.meta_path.insert(0, finder)
    return True
