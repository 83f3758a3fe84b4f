#!/usr/bin/env bash
# The smallest useful device run (about 3 minutes), for a session with little device time
# left: install (bench/device_run.sh), the CUDA tests of the device-resident path (device
# lines and segments, graphs, workspaces), issue 8's frame table at 576x324 and 1080p, and a
# short CPU-vs-CUDA parity. Results under $OUT. bench/device_session.sh is the full run.
set -uo pipefail
out=${OUT:-/tmp/out}; mkdir -p "$out"
repo=$(pwd)
export OPENBLAS_NUM_THREADS=1
timeout 120 bash bench/device_run.sh tests -rf \
    -k "cuda and (test_device_lines or test_graph or test_workspace or test_detect or test_interop)" 2>&1 | tail -25
export PYTHONPATH=/tmp/vp:/tmp/site VPACCEL_KERNEL_CACHE=/tmp/warpcache PYTHONUNBUFFERED=1
cd /tmp
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader | tee "$out/card.txt"
timeout 60 python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080 --reps 30 --json "$out/gpu-frame.json" \
    > "$out/gpu-frame.md" 2>&1
cat "$out/gpu-frame.md"
timeout 30 python3 "$repo/bench/parity.py" --frames "${1:-30}" --json "$out/parity.json" --md "$out/parity.md" 2>&1 | tail -8
