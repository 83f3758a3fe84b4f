#!/usr/bin/env bash
# The session's measurements on the device machine in one call (within its 10 minutes):
# install (bench/device_run.sh), the CUDA tests, bench/gpu_frame.py (issue 8's table), CPU vs
# CUDA parity (bench/parity.py) and a soak (bench/soak.py). Results under $OUT.
# Usage, after the wheel parts are in /tmp/w: bash bench/device_session.sh [parity frames] [soak frames]
set -uo pipefail
out=${OUT:-/tmp/out}; mkdir -p "$out"
repo=$(pwd)
export OPENBLAS_NUM_THREADS=1
timeout 150 bash bench/device_run.sh tests -k cuda --continue-on-collection-errors -rf 2>&1 | tail -40
export PYTHONPATH=/tmp/vp:/tmp/site VPACCEL_KERNEL_CACHE=/tmp/warpcache PYTHONUNBUFFERED=1
cd /tmp
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader | tee "$out/card.txt"
timeout 80 python3 "$repo/bench/gpu_frame.py" --reps 30 --json "$out/gpu-frame.json" > "$out/gpu-frame.md" 2>&1
cat "$out/gpu-frame.md"
timeout 40 python3 "$repo/bench/parity.py" --frames "${1:-100}" --json "$out/parity.json" --md "$out/parity.md" 2>&1 | tail -8
timeout 35 python3 "$repo/bench/soak.py" --frames "${2:-10000}" --device cuda --every 5000 --json "$out/soak.json" \
    --md "$out/soak.md" 2>&1 | tail -8
