"""vpaccel's build backend: setuptools, with an editable install that is a ``sys.path`` entry.

Every hook is setuptools' own (``setuptools.build_meta``) except :func:`build_editable`.
setuptools installs a flat-layout project like this one (``vpaccel/`` and ``kernels/`` side by
side, ``kernels/`` mapped to ``vpaccel.kernels``) in editable mode through a meta-path finder
that it *appends* to ``sys.meta_path``, so it is asked only after the standard path finder
has searched every ``sys.path`` entry and found nothing. The standard finder, though, turns a
plain folder named ``vpaccel`` into a namespace package: run from the folder that holds a
clone named ``vpaccel/``, ``import vpaccel`` gives an empty namespace package and the install
is never consulted (pypa/setuptools#3557). setuptools' other modes do not fit: ``compat``
puts the whole checkout on ``sys.path`` (a top-level ``kernels`` becomes importable) and
``strict`` links every file into a tree that must be rebuilt after adding a module.

:func:`build_editable` therefore replaces the finder in setuptools' editable wheel with one
``sys.path`` entry, placed among site-packages' own entries, whose path hook finds the
checkout's ``vpaccel`` package and no other name. A regular package found on any
``sys.path`` entry wins over a namespace portion, so the clone's folder no longer hides the
install, while a checkout that is itself first on ``sys.path`` (``python -m pytest`` in its
root) is still the one imported, as with any installed package. ``vpaccel.kernels`` is then
found by ``vpaccel/_layout.py``, as in every source checkout. ``--config-settings
editable_mode=strict`` (or ``compat``) still gives setuptools' own modes.

This file runs only at build time (``backend-path`` in ``pyproject.toml``); it imports only
the standard library and setuptools.
"""

from __future__ import annotations

import base64
import hashlib
import os
import re
import zipfile
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403 (every other PEP 517/660 hook, unchanged)

__all__ = [
    "build_editable", "build_sdist", "build_wheel", "get_requires_for_build_editable",
    "get_requires_for_build_sdist", "get_requires_for_build_wheel",
    "prepare_metadata_for_build_editable", "prepare_metadata_for_build_wheel",
    "editable_files",
]

# Top-level package -> its folder in the checkout, as pyproject's [tool.setuptools.package-dir]
# maps it (tests/test_packaging.py checks the two agree). Subpackages need no entry: they are
# found through the package's __path__ (and vpaccel.kernels through vpaccel/_layout.py).
TOP_LEVEL = {"vpaccel": "vpaccel"}

_MODULE_TEMPLATE = '''\
"""vpaccel installed in editable mode from {root!r} (see build_support/vpaccel_build.py there).

The .pth file beside this module runs :func:`install`, which adds one entry to ``sys.path``
(where site-packages' own entries are) whose path hook finds only the checkout's top-level
packages. Being a path entry, it follows Python's rule that a regular package on any
``sys.path`` entry wins over a namespace portion, so a folder named like the package in the
current directory does not hide the install.
"""
import os
import sys
from importlib.util import spec_from_file_location

PACKAGES = {packages!r}
PATH_ENTRY = {entry!r}


class _Finder:
    """The path-entry finder of ``PATH_ENTRY``: the checkout's top-level packages only."""

    def find_spec(self, fullname, target=None):
        folder = PACKAGES.get(fullname)
        if folder is None:
            return None
        init = os.path.join(folder, "__init__.py")
        if not os.path.isfile(init):
            return None
        return spec_from_file_location(fullname, init, submodule_search_locations=[folder])

    def invalidate_caches(self):
        pass

    def iter_modules(self, prefix=""):
        # pkgutil.iter_modules() (pydoc, plugin scans) lists the packages as a folder would.
        for name in sorted(PACKAGES):
            yield prefix + name, True


def _hook(path):
    if path == PATH_ENTRY:
        return _Finder()
    raise ImportError("not " + PATH_ENTRY)


def install():
    # First among the hooks: PATH_ENTRY is no folder, and no other hook should try it.
    if _hook not in sys.path_hooks:
        sys.path_hooks.insert(0, _hook)
    if PATH_ENTRY not in sys.path:
        sys.path.append(PATH_ENTRY)
'''


def editable_files(pth_name: str, root: str | os.PathLike) -> dict[str, str]:
    """The files that make the editable install of the checkout ``root``.

    Parameters
    ----------
    pth_name : str
        The name setuptools gave its ``.pth`` file, e.g. ``__editable__.vpaccel-0.1.0.pth``;
        ours keeps it (pip and ``pip uninstall`` know it from RECORD).
    root : path-like
        The checkout (the folder of ``pyproject.toml``).

    Returns
    -------
    dict of str to str
        Archive name -> text: the ``.pth`` file and the module it imports.
    """
    stem = pth_name[: -len(".pth")]
    module = re.sub(r"\W", "_", stem) + "_path_entry"
    root = os.path.abspath(root)
    packages = {name: os.path.join(root, folder) for name, folder in TOP_LEVEL.items()}
    text = _MODULE_TEMPLATE.format(root=root, packages=packages, entry=stem + ".path_entry")
    return {pth_name: f"import {module}; {module}.install()\n", f"{module}.py": text}


def _record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def _rewrite(wheel: Path, root: Path) -> None:
    """Swap setuptools' top-level ``__editable__*`` files in ``wheel`` for ours; redo RECORD."""
    with zipfile.ZipFile(wheel) as zin:
        items = [(info, zin.read(info)) for info in zin.infolist()]
    ours = [n for n, _ in ((i.filename, d) for i, d in items)
            if "/" not in n and n.startswith("__editable__") and n.endswith(".pth")]
    if len(ours) != 1:
        raise RuntimeError(f"vpaccel_build: expected one __editable__*.pth in {wheel.name}, "
                           f"found {ours}")
    added = {n: t.encode() for n, t in editable_files(ours[0], root).items()}
    kept = [(i, d) for i, d in items
            if not ("/" not in i.filename and i.filename.startswith("__editable__"))
            and not i.filename.endswith(".dist-info/RECORD")]
    record = next(i.filename for i, _ in items if i.filename.endswith(".dist-info/RECORD"))
    lines = [_record_line(i.filename, d) for i, d in kept]
    lines += [_record_line(n, d) for n, d in added.items()] + [f"{record},,"]
    tmp = wheel.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for info, data in kept:
            zout.writestr(info, data)
        for name, data in added.items():
            zout.writestr(name, data)
        zout.writestr(record, "\n".join(lines) + "\n")
    os.replace(tmp, wheel)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    """PEP 660 hook: setuptools' editable wheel with its finder replaced by a path entry
    (module docstring); ``editable_mode=strict`` or ``compat`` is passed on unchanged."""
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    settings = config_settings or {}
    mode = settings.get("editable-mode") or settings.get("editable_mode") or "lenient"
    if str(mode).lower() == "lenient":
        _rewrite(Path(wheel_directory, name), Path.cwd())
    return name
