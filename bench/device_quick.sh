#!/usr/bin/env bash
# The smallest useful device run (about 3 minutes), for a session with little device time
# left, most telling first (a run cut short still brings back what it wrote): install
# (bench/device_run.sh), issue 8's frame table at 576x324 (the whole device-resident path,
# with the previous design side by side), the CUDA tests of that path (device lines and
# segments, graphs, workspaces, interop), the table at 1080p, a short CPU-vs-CUDA parity.
# Results under $OUT. bench/device_session.sh is the full run.
set -uo pipefail
out=${OUT:-/tmp/out}; mkdir -p "$out"
repo=$(pwd)
export OPENBLAS_NUM_THREADS=1
timeout 60 bash bench/device_run.sh none > "$out/install.txt" 2>&1
export PYTHONPATH=/tmp/vp:/tmp/site VPACCEL_KERNEL_CACHE=/tmp/warpcache PYTHONUNBUFFERED=1
(cd /tmp && nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader | tee "$out/card.txt"
 timeout 60 python3 "$repo/bench/gpu_frame.py" --sizes 576x324 --reps 30 --json "$out/gpu-frame-576.json" \
     > "$out/gpu-frame-576.md" 2>&1; cat "$out/gpu-frame-576.md")
timeout 120 bash bench/device_run.sh tests -rf \
    -k "cuda and (test_vp_device or test_fused or test_device_lines or test_graph or test_workspace or test_detect or test_interop)" 2>&1 | tail -25
(cd /tmp && timeout 60 python3 "$repo/bench/vp_device_time.py" --device cuda --reps 50 --block-dims 32 64 256 --json "$out/vp-device.json" 2>&1 | tail -5)
cd /tmp
timeout 40 python3 "$repo/bench/gpu_frame.py" --sizes 1920x1080 --reps 20 --json "$out/gpu-frame-1080.json" \
    > "$out/gpu-frame-1080.md" 2>&1
cat "$out/gpu-frame-1080.md"
timeout 40 python3 "$repo/bench/kernel_times.py" --json "$out/kernel-times.json" 2>&1 | tail -24
timeout 30 python3 "$repo/bench/parity.py" --frames "${1:-30}" --json "$out/parity.json" --md "$out/parity.md" 2>&1 | tail -8
