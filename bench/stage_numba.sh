#!/usr/bin/env bash
# Download numba and llvmlite for the device machine (Python 3.12, x86-64, no package index
# there) into .whl/ (ignored by git): the CPU path's compiled loops import numba, and the
# device has none. Carry each wheel in a call of its own (llvmlite is ~57 MiB of the 64 MiB
# a call carries) to /tmp/w/; bench/device_run.sh installs what it finds there.
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
mkdir -p .whl
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo '/.whl/' >> .git/info/exclude
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 -d .whl numba llvmlite
ls -la .whl/numba-*.whl .whl/llvmlite-*.whl
