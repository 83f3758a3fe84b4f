#!/usr/bin/env bash
# CI logic for vpaccel (called by .ci/run). Installs the package with its test extra into a
# fresh virtual environment, checks the packaging (vpaccel.kernels imports, a top-level
# `kernels` does not), runs the README's test command, then smoke-runs the benchmarks.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
venv=${VPACCEL_CI_VENV:-"$root/.ci-venv"}
py=${PYTHON:-python3}

echo "== fresh virtual environment: $venv"
rm -rf "$venv"
"$py" -m venv "$venv"
# shellcheck disable=SC1091
source "$venv/bin/activate"
python -m pip install -q --upgrade pip
# Warp's kernel cache goes to a folder of this run (one cache per concurrently compiling process).
export VPACCEL_KERNEL_CACHE="$venv/warp-cache"

echo "== normal install with the test extra"
python -m pip install -q ".[test]"
python -m pip check
(
  cd /tmp
  python -c "import vpaccel, vpaccel.kernels, vpaccel.kernels.filters; print('vpaccel', vpaccel.__version__, 'from', vpaccel.__file__)"
  if python -c "import kernels" 2>/dev/null; then
    echo "FAIL: a top-level module 'kernels' is importable after installation" >&2
    exit 1
  fi
)

echo "== python -m pytest from the checkout (the source tree shadows the install; vpaccel._layout maps kernels/)"
python -m pytest -q -x tests/test_io.py tests/test_draw.py

echo "== vpaccel --help answers quickly (measured, not asserted)"
(cd /tmp && python - <<'PY'
import subprocess, sys, time, shutil
exe = shutil.which("vpaccel")
runs = []
for _ in range(3):
    t0 = time.perf_counter(); subprocess.run([exe, "--help"], check=True, capture_output=True)
    runs.append(time.perf_counter() - t0)
print(f"vpaccel --help: best of 3 {min(runs):.3f} s")
PY
)

echo "== the README's test command"
# (kept equal to the README's "Run the tests" line)
pytest

echo "== benchmarks smoke run (no timing)"
if [ -d bench ] && ls bench/test_*.py >/dev/null 2>&1; then
  pytest bench/ --benchmark-disable -q
fi

echo "== editable install: the same import rules"
python -m pip install -q --no-deps -e .
(
  cd /tmp
  python -c "import vpaccel.kernels.filters as k; print('editable vpaccel.kernels from', k.__file__)"
  if python -c "import kernels" 2>/dev/null; then
    echo "FAIL: a top-level module 'kernels' is importable in an editable install" >&2
    exit 1
  fi
)
echo "== editable install (plain pip install -e) run from the clone's parent folder"
# `python -c ...` in the folder that holds a clone named vpaccel/ sees the clone as a namespace
# package; setuptools' own editable finder is asked only after that (pypa/setuptools#3557).
# build_support/vpaccel_build.py makes the editable install a sys.path entry, which wins.
par=$(mktemp -d)
git clone -q "$root" "$par/vpaccel"
parent_checks() {  # $1: the mode's name, for the messages
  (
    cd "$par"
    python -c "import vpaccel, vpaccel.kernels.filters as k, vpaccel.io; assert vpaccel.__file__, 'namespace package'; print('$1, from the parent folder:', vpaccel.__file__, k.__file__)"
    python -c "import numpy as np, vpaccel; r = vpaccel.detect(np.zeros((48, 64, 3), np.uint8)); assert r.vp is None, r; print('$1: vpaccel.detect ->', r)"
    if python -c "import kernels" 2>/dev/null; then
      echo "FAIL: a top-level module 'kernels' is importable in a $1 editable install" >&2
      exit 1
    fi
  )
}
(cd "$par/vpaccel" && python -m pip install -q --no-deps -e .)
parent_checks plain
echo "== editable install (strict mode) run from the clone's parent folder"
python -m pip install -q --no-deps -e "$par/vpaccel" --config-settings editable_mode=strict
parent_checks strict
echo "== python -m pytest from a fresh clone (editable install of that clone)"
(cd "$par/vpaccel" && python -m pip install -q --no-deps -e . && python -m pytest -q -x tests/test_io.py tests/test_packaging.py)
python -m pip install -q --no-deps -e .
rm -rf "$par"
echo "== CI passed"
