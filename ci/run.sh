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
echo "== CI passed"
