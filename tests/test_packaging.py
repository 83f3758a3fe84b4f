"""The editable install is a ``sys.path`` entry (``build_support/vpaccel_build.py``).

The build runs on a copy of the checkout in a folder named ``vpaccel`` (the name a clone
gets); its wheel's top-level files are put in a fresh site folder, and a Python started in
the copy's PARENT folder (where the standard path finder would take the copy for a
namespace package, pypa/setuptools#3557) must import the copy's regular package, with
``vpaccel.kernels`` from the copy's ``kernels/`` and no top-level ``kernels``.
ci/run.sh does the same with a real ``pip install -e .`` in a fresh virtual environment.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BACKEND = ROOT / "build_support"


def _can_build_wheels() -> bool:
    # setuptools >= 70.1 has bdist_wheel built in; older ones need the `wheel` package.
    try:
        import setuptools
        from setuptools.command import editable_wheel  # noqa: F401 (>= 64)
    except ImportError:
        return False
    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    if (major, minor) >= (70, 1):
        return True
    try:
        import wheel  # noqa: F401
    except ImportError:
        return False
    return True


pytestmark = pytest.mark.skipif(not _can_build_wheels(),
                                reason="needs setuptools >= 70.1 (the test extra) to build wheels")


def _copy_checkout(dest: Path) -> Path:
    """The files a build needs, copied to ``dest`` (no caches, no build outputs)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    dest.mkdir(parents=True)
    for name in ("pyproject.toml", "README.md", "MANIFEST.in"):
        shutil.copy2(ROOT / name, dest / name)
    for name in ("build_support", "vpaccel", "kernels"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    return dest


def _build_editable(checkout: Path, out: Path, **settings) -> Path:
    """Run the backend's PEP 660 hook in a subprocess, as a build frontend would."""
    out.mkdir()
    code = ("import json, sys; sys.path.insert(0, 'build_support'); import vpaccel_build as b; "
            f"name = b.build_editable({str(out)!r}, {settings!r} or None); "
            f"open({str(out / 'name.json')!r}, 'w').write(json.dumps(name))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=checkout, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / json.loads((out / "name.json").read_text())


def _install_top_level(wheel: Path, site: Path) -> list[str]:
    """What an installer puts in site-packages from an editable wheel, except dist-info."""
    site.mkdir()
    with zipfile.ZipFile(wheel) as z:
        names = [n for n in z.namelist() if "/" not in n]
        for n in names:
            (site / n).write_bytes(z.read(n))
    return names


_PROBE = """
import importlib.util, json, pkgutil, site, sys
site.addsitedir({site!r})      # the editable install first, then this venv's packages
site.addsitedir({venv_site!r})
import vpaccel
out = {{"file": vpaccel.__file__,
        "listed": [m.ispkg for m in pkgutil.iter_modules() if m.name == "vpaccel"],
        "kernels": importlib.util.find_spec("vpaccel.kernels.filters").origin,
        "top_level_kernels": importlib.util.find_spec("kernels") is not None}}
print(json.dumps(out))
"""


def _probe(cwd: Path, site: Path) -> dict:
    # -S: no site-packages but the ones named (this venv has its own editable vpaccel).
    code = _PROBE.format(site=str(site), venv_site=sysconfig.get_paths()["purelib"])
    proc = subprocess.run([sys.executable, "-S", "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def editable(tmp_path_factory):
    base = tmp_path_factory.mktemp("editable")
    checkout = _copy_checkout(base / "vpaccel")
    wheel = _build_editable(checkout, base / "dist")
    names = _install_top_level(wheel, base / "site")
    return base, checkout, wheel, names


def test_the_wheel_holds_a_path_entry_not_setuptools_finder(editable):
    _, checkout, wheel, names = editable
    assert sorted(n.endswith(".pth") for n in names) == [False, True]
    assert not any(n.endswith("_finder.py") for n in names), names
    with zipfile.ZipFile(wheel) as z:
        record = next(n for n in z.namelist() if n.endswith(".dist-info/RECORD"))
        listed = {line.split(",")[0] for line in z.read(record).decode().splitlines() if line}
        assert listed == set(z.namelist()), "RECORD must list exactly the wheel's files"
        module = next(n for n in names if n.endswith(".py"))
        assert repr(str(checkout / "vpaccel")) in z.read(module).decode()


def test_imports_from_the_clones_parent_folder(editable):
    base, checkout, _, _ = editable
    got = _probe(base, base / "site")
    assert got["file"] == str(checkout / "vpaccel" / "__init__.py")  # not a namespace package
    assert got["kernels"] == str(checkout / "kernels" / "filters.py")
    assert not got["top_level_kernels"]
    assert got["listed"] == [True]  # pkgutil sees one package vpaccel (the clone folder is none)


def test_a_checkout_first_on_sys_path_still_wins(editable, tmp_path):
    base, checkout, _, _ = editable
    other = _copy_checkout(tmp_path / "other")
    got = _probe(other, base / "site")  # cwd (sys.path[0]) is another checkout's root
    assert got["file"] == str(other / "vpaccel" / "__init__.py")
    assert got["kernels"] == str(other / "kernels" / "filters.py")


def test_strict_mode_is_setuptools_own(tmp_path):
    checkout = _copy_checkout(tmp_path / "vpaccel")
    wheel = _build_editable(checkout, tmp_path / "dist", **{"editable_mode": "strict"})
    with zipfile.ZipFile(wheel) as z:
        pth = next(n for n in z.namelist() if n.endswith(".pth"))
        assert "__editable__" in z.read(pth).decode()  # a path into build/__editable__...
        assert not any(n.endswith("_path_entry.py") for n in z.namelist())


def test_top_level_map_agrees_with_pyproject():
    tomllib = pytest.importorskip("tomllib")
    sys.path.insert(0, str(BACKEND))
    try:
        import vpaccel_build
    finally:
        sys.path.remove(str(BACKEND))
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert config["build-system"]["build-backend"] == "vpaccel_build"
    assert config["build-system"]["backend-path"] == ["build_support"]
    package_dir = config["tool"]["setuptools"]["package-dir"]
    top = {k: v for k, v in package_dir.items() if "." not in k}
    assert vpaccel_build.TOP_LEVEL == top
