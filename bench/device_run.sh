#!/usr/bin/env bash
# One call on the H100 machine (see shared/device/H100.md): install Warp from the carried
# wheel parts and vpaccel into /tmp, then run the CUDA tests and (optionally) benchmarks.
# Logs and results go to $OUT. Usage: bash bench/device_run.sh [tests|gpu|bench|all] [pytest args...]
set -uo pipefail
what=${1:-all}; shift || true
out=${OUT:-/tmp/out}; mkdir -p "$out"
if [ ! -d /tmp/site/warp ]; then
  if ls /tmp/w/warp.part.* >/dev/null 2>&1; then
    # the wheel's file name (pip checks it against the wheel's metadata) comes in .whl/NAME
    name=$(cat /tmp/w/NAME 2>/dev/null || echo warp_lang-1.20.1-py3-none-manylinux_2_28_x86_64.whl)
    cat /tmp/w/warp.part.* > "/tmp/w/$name"
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site "/tmp/w/$name"
  fi
fi
[ -d /tmp/site/warp ] || { echo 'warp is missing: bring the parts over again'; exit 3; }
# numba and llvmlite (the CPU path's compiled loops; bench/stage_numba.sh), where carried
if [ ! -d /tmp/site/numba ] && ls /tmp/w/numba-*.whl /tmp/w/llvmlite-*.whl >/dev/null 2>&1; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site /tmp/w/numba-*.whl \
    /tmp/w/llvmlite-*.whl || echo 'numba could not be installed: the CPU path will fail'
fi
rm -rf /tmp/vp && python3 -m pip install -q --no-deps --no-build-isolation --target /tmp/vp . >"$out/install.log" 2>&1 || { cat "$out/install.log"; exit 4; }
export PYTHONPATH=/tmp/vp:/tmp/site PYTHONUNBUFFERED=1 VPACCEL_KERNEL_CACHE=/tmp/warpcache
repo=$(pwd)
cd /tmp
python3 -c "import vpaccel, warp as wp; print('vpaccel', vpaccel.__file__); print('cuda', vpaccel.cuda_devices())"
nvidia-smi --query-gpu=name,driver_version,clocks.sm,temperature.gpu --format=csv,noheader
rc=0
if [ "$what" = tests ] || [ "$what" = all ]; then
  python3 -m pytest "$repo/tests" -q --maxfail=25 --rootdir "$repo" -p no:cacheprovider "$@" 2>&1 | tee "$out/tests.log" | tail -40
  rc=${PIPESTATUS[0]}
fi
if [ "$what" = gpu ] || [ "$what" = all ]; then
  # issue 8's goal table: frame on the device / from numpy, graph or not, batch, per stage
  python3 "$repo/bench/gpu_frame.py" --json "$out/gpu-frame.json" 2>&1 | tee "$out/gpu-frame.md"
  # the GPU peers (CuPy + PyTorch) of shared/device, same machine, same run
  mkdir -p /tmp/peer/probe && cp "$repo"/bench/peers/gpu/*.py /tmp/peer/probe/ && \
    (cd /tmp/peer && python3 probe/gpu_peers.py 2>&1 | tee "$out/gpu-peers.log" | tail -20)
fi
if [ "$what" = bench ] || [ "$what" = all ]; then
  python3 -m pytest "$repo/bench" -q --rootdir "$repo" -p no:cacheprovider --benchmark-json="$out/bench-h100.json" "$@" \
    2>&1 | tee "$out/bench.log" | tail -60
fi
exit $rc
