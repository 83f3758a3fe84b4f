#!/usr/bin/env bash
# A device run for batches (issue 8, deliverable 4) and the changes since the last H100 run,
# most telling first; results under $OUT. Usage: bash bench/device_batch.sh [main|soak|final|check|quick]
# (main: about 5 minutes; soak: a million frames through batches of 64, about 3-5 minutes;
# check: the CUDA tests, the 576x324 frame and batch tables, kernel times; final: check + soak;
# quick: the batch tests, B = 64 at 576x324 and its kernels, about 2 minutes;
# s7: quick, then the soak, most telling first, about 5-8 minutes;
# rest: the parity run, one frame at 576x324 and 1080p, 1080p batches, the CUDA tests of the
# detector's paths, about 5-8 minutes (the call after s7, on the warm machine);
# s8: everything that issues 8 and 12 wait for in one call of CALL_S (570) seconds, each step
# capped to what is left: the batch tests, B = 64, the parity run, the soak, the kernels;
# s9a, s9b: session 9 (see there); s11, s11b, s11c, s11d, s11e: session 11 (see there); s12: session
# 12's changes, never run on CUDA (see there); SOAK_FRAMES: the soak's frames, default 1,000,000)
set -uo pipefail
part=${1:-main}
out=${OUT:-/tmp/out}; mkdir -p "$out"
repo=$(pwd)
export OPENBLAS_NUM_THREADS=1
# (the device machine brings back at most 8 files: the installs' logs stay in /tmp)
OUT=/tmp/logs timeout 90 bash bench/device_run.sh none > /tmp/install.txt 2>&1
export PYTHONPATH=/tmp/vp:/tmp/site VPACCEL_KERNEL_CACHE=/tmp/warpcache PYTHONUNBUFFERED=1
git -C "$repo" log --oneline -1 2>/dev/null
grep -m1 "model name" /proc/cpuinfo  # (the host-bound columns depend on it)
cd /tmp
cap() { local left=$(( ${CALL_S:-570} - SECONDS - ${2:-0} )); [ "$left" -gt "$1" ] && left=$1; [ "$left" -lt 5 ] && left=5; echo "$left"; }
# the baseline tree (devbase/, untracked: `git archive COMMIT vpaccel kernels pyproject.toml
# build_support MANIFEST.in README.md | tar -x -C devbase`, removed after the run) installed
# beside the new one; pp_of WHO: the PYTHONPATH of "base" or "new"; batches WHO JSON CAP
# RESERVE: batch_time.py's B = 64 row at 576x324 for that tree
base=/tmp/vpbase
install_base() {
  [ -d "$repo/devbase" ] || return 0
  rm -rf "$base" && (cd "$repo/devbase" && python3 -m pip install -q --no-deps --no-build-isolation --target "$base" . \
    > /tmp/logs/base-install.log 2>&1) || echo "the baseline did not install"
}
pp_of() { if [ "$1" = base ]; then echo "$base:/tmp/site"; else echo /tmp/vp:/tmp/site; fi; }
batches() {
  echo "== $1: batches at ${SECONDS}s"
  PYTHONPATH=$(pp_of "$1") timeout "$(cap "$3" "${4:-0}")" python3 "$repo/bench/batch_time.py" --sizes 576x324 --batches 64 \
      --reps 5 --json "$2" 2>&1 | tail -1
}
if [ "$part" = s8 ] || [ "$part" = s8a ]; then
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 150)" bash bench/device_run.sh tests -rf -x -k "cuda and test_batch" 2>&1) | tail -6
timeout "$(cap 90)" python3 "$repo/bench/batch_time.py" --sizes 576x324 --batches 64 --reps 5 --json "$out/batch.json" 2>&1
echo "parity at ${SECONDS}s"
timeout "$(cap 150 20)" python3 "$repo/bench/parity.py" --frames 1000 --json "$out/parity-1000.json" --md "$out/parity-1000.md" \
    > /dev/null 2>&1; tail -12 "$out/parity-1000.md" 2>/dev/null
echo "done at ${SECONDS}s"
fi
if [ "$part" = s8 ] || [ "$part" = s8b ]; then
echo "soak at ${SECONDS}s"
timeout "$(cap 400 40)" python3 "$repo/bench/soak.py" --frames ${SOAK_FRAMES:-1000000} --device cuda --api batch --batch 128 --chunk 64 \
    --on-device --every 50000 --progress --json "$out/soak-batch.json" --md "$out/soak-batch.md" > /dev/null 2> "$out/soak-progress.txt"
tail -3 "$out/soak-progress.txt"; cat "$out/soak-batch.md" 2>/dev/null
echo "kernels at ${SECONDS}s"
timeout "$(cap 60)" python3 "$repo/bench/kernel_times.py" --top 30 --batch 64 > "$out/kernel-times-b64.md" 2>&1
head -24 "$out/kernel-times-b64.md"
fi
if [ "$part" = main ] || [ "$part" = final ] || [ "$part" = check ]; then
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
# 1. correctness of the new paths on CUDA (batches with stream branches, merge_block, ties)
(cd "$repo" && OUT=/tmp/logs timeout 120 bash bench/device_run.sh tests -rf -x \
    -k "cuda and (test_batch or test_graph or test_vp_device or test_device_lines or find_runs or test_detect)" \
    2>&1) | tail -15
# 2. batches (batched launches) against B branches and frames one by one; the batch's kernels
timeout 150 python3 "$repo/bench/batch_time.py" --sizes 576x324 --batches 16,64 --reps 6 --json "$out/batch.json" 2>&1
timeout 60 python3 "$repo/bench/kernel_times.py" --top 40 --batch 64 > "$out/kernel-times-b64.md" 2>&1
head -30 "$out/kernel-times-b64.md"
# 3. one frame (a batch of one through the batched kernels), then 1080p batches
timeout 60 python3 "$repo/bench/gpu_frame.py" --sizes 576x324 --reps 20 --json "$out/gpu-frame-576.json" 2>&1 | head -8
[ "$part" = main ] && timeout 120 python3 "$repo/bench/batch_time.py" --sizes 1920x1080 --batches 64 --reps 5 \
    --json "$out/batch-1080.json" 2>&1 | tail -1
fi
if [ "$part" = quick ] || [ "$part" = s7 ]; then
# the least that tells: the batched chain's CUDA tests, B = 64 against B branches, its kernels
(cd "$repo" && OUT=/tmp/logs timeout 150 bash bench/device_run.sh tests -rf -x -k "cuda and test_batch" 2>&1) | tail -6
timeout 100 python3 "$repo/bench/batch_time.py" --sizes 576x324 --batches 64 --reps 5 --json "$out/batch.json" 2>&1
timeout 60 python3 "$repo/bench/kernel_times.py" --top 30 --batch 64 > "$out/kernel-times-b64.md" 2>&1
head -24 "$out/kernel-times-b64.md"
fi
if [ "$part" = soak ] || [ "$part" = final ] || [ "$part" = s7 ]; then
# 4. a million frames through batches of 64: memory flat, answers unchanged
left=$(( ${CALL_S:-570} - SECONDS )); [ "$left" -gt 360 ] && left=360  # inside the call's limit (CALL_S)
timeout "$left" python3 "$repo/bench/soak.py" --frames ${SOAK_FRAMES:-1000000} --device cuda --api batch --batch 128 --chunk 64 --on-device --every 50000 \
    --progress --json "$out/soak-batch.json" --md "$out/soak-batch.md" > /dev/null 2> "$out/soak-progress.txt"
tail -3 "$out/soak-progress.txt"; cat "$out/soak-batch.md" 2>/dev/null
fi
if [ "$part" = rest ]; then
# 5. parity of the batched kernels (a frame is a batch of one) against the OpenCV/numpy twins
timeout 150 python3 "$repo/bench/parity.py" --frames 1000 --json "$out/parity-1000.json" --md "$out/parity-1000.md" \
    > /dev/null 2>&1; tail -12 "$out/parity-1000.md" 2>/dev/null
timeout 60 python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080 --reps 20 --json "$out/gpu-frame.json" 2>&1 | head -12
timeout 100 python3 "$repo/bench/batch_time.py" --sizes 1920x1080 --batches 64 --reps 5 --json "$out/batch-1080.json" 2>&1 | tail -3
(cd "$repo" && OUT=/tmp/logs timeout 150 bash bench/device_run.sh tests -rf \
    -k "cuda and (test_graph or test_vp_device or test_device_lines or find_runs or test_detect or parity)" 2>&1) | tail -8
fi
if [ "$part" = s9a ]; then
# session 9: the gate's span in vote_dual and the listed peaks (commits 20f1e2a, 9fb983a), and
# session 10's blur_sobel_strip (5d1a246) and 512-row segment read-back (d144239), against the tree before them (devbase/, untracked, made before the run with
# `mkdir devbase && git archive 837c9ec vpaccel kernels pyproject.toml build_support MANIFEST.in README.md | tar -x -C devbase`
# and removed after it), side by side on one machine, most telling first
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
install_base
for who in base new; do
  echo "== $who: kernels of a batch of 64 at ${SECONDS}s"
  PYTHONPATH=$(pp_of $who) timeout "$(cap 80)" python3 "$repo/bench/kernel_times.py" --top 16 --batch 64 \
      > "$out/kernels-b64-$who.md" 2>&1
  head -20 "$out/kernels-b64-$who.md"
  batches $who "$out/batch-$who.json" 100
done
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 170 60)" bash bench/device_run.sh tests -rf -x \
    -k "cuda and (test_batch or test_cpu_path or test_hough or test_device_lines or test_fused or test_graph)" 2>&1) | tail -6
echo "== one frame at ${SECONDS}s"
timeout "$(cap 60 30)" python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080 --reps 20 --json "$out/gpu-frame.json" 2>&1 | head -10
timeout "$(cap 40)" python3 "$repo/bench/kernel_times.py" --top 12 > "$out/kernels-b1.md" 2>&1; head -14 "$out/kernels-b1.md"
echo "done at ${SECONDS}s"
fi
if [ "$part" = s9b ]; then
# the warm machine's second call: the VP block of 32 threads, parity, 1080p batches, the soak
timeout "$(cap 70)" python3 "$repo/bench/kernel_times.py" --top 8 --vp-block-dim 32 > "$out/kernels-b1-vp32.md" 2>&1
head -10 "$out/kernels-b1-vp32.md"
echo "parity at ${SECONDS}s"
timeout "$(cap 170 20)" python3 "$repo/bench/parity.py" --frames 1000 --json "$out/parity-1000.json" --md "$out/parity-1000.md" \
    > /dev/null 2>&1; tail -12 "$out/parity-1000.md" 2>/dev/null
echo "1080p at ${SECONDS}s"
timeout "$(cap 100 30)" python3 "$repo/bench/batch_time.py" --sizes 1920x1080 --batches 64 --reps 3 --json "$out/batch-1080.json" 2>&1 | tail -1
echo "soak at ${SECONDS}s"
timeout "$(cap 200 10)" python3 "$repo/bench/soak.py" --frames ${SOAK_FRAMES:-1000000} --device cuda --api batch --batch 128 --chunk 64 \
    --on-device --every 50000 --progress --json "$out/soak-batch.json" --md "$out/soak-batch.md" > /dev/null 2> "$out/soak-progress.txt"
tail -3 "$out/soak-progress.txt"; cat "$out/soak-batch.md" 2>/dev/null
echo "done at ${SECONDS}s"
fi
if [ "$part" = s11 ]; then
# session 11, one call: blur_sobel_strip with its edge columns in a launch of their own and its
# rows per thread (the one-kernel form ran 11 ms a batch of 64 on the H100), the fused and
# batch CUDA tests, batches against the baseline (devbase/, as in s9a), parity, the soak, a frame
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
for rows in 0 4 8 16 32; do
  echo "== strip rows $rows (0: blur_q8 + sobel3), a batch of 64 at ${SECONDS}s"
  timeout "$(cap 40)" python3 "$repo/bench/kernel_times.py" --top 5 --batch 64 --strip-rows "$rows" 2>&1 | head -6 | tee -a "$out/strip-rows.md"
done
for rows in 0 16; do
  echo "== strip rows $rows, one frame"
  timeout "$(cap 30)" python3 "$repo/bench/kernel_times.py" --top 3 --strip-rows "$rows" 2>&1 | head -4 | tee -a "$out/strip-rows.md"
done
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 120 300)" bash bench/device_run.sh tests -rf -x -k "cuda and (test_fused or test_batch)" 2>&1) | tail -4
install_base
for who in base new; do
  batches $who "$out/batch-$who.json" 60 280
done
echo "== parity at ${SECONDS}s"
timeout "$(cap 170 230)" python3 "$repo/bench/parity.py" --frames 1000 --json /tmp/logs/parity-1000.json --md "$out/parity-1000.md" \
    > /dev/null 2>&1; tail -12 "$out/parity-1000.md" 2>/dev/null
echo "== soak at ${SECONDS}s"
timeout "$(cap 200 30)" python3 "$repo/bench/soak.py" --frames ${SOAK_FRAMES:-1000000} --device cuda --api batch --batch 128 --chunk 64 \
    --on-device --every 50000 --progress --json "$out/soak-batch.json" --md "$out/soak-batch.md" > /dev/null 2> "$out/soak-progress.txt"
tail -2 "$out/soak-progress.txt"; cat "$out/soak-batch.md" 2>/dev/null
echo "== one frame at ${SECONDS}s"
timeout "$(cap 40)" python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080 --reps 20 --json "$out/gpu-frame.json" 2>&1 | head -8
echo "done at ${SECONDS}s"
fi
if [ "$part" = s11b ]; then
# session 11's second call: blur_sobel_strip in one launch again (the edge columns' row sums
# through the border rule) against bd977bb (devbase/: its two launches), the host part of a
# batch trimmed, the CUDA tests, the goal table (one frame at three sizes), the peers of the
# same run (CuPy + PyTorch; OpenCV on all cores), 1080p batches, a 100,000-frame soak of detect
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
install_base
k="$out/kernels.md"
for who in new base; do
  echo "== $who: a batch of 64 at ${SECONDS}s" | tee -a "$k"
  PYTHONPATH=$(pp_of $who) timeout "$(cap 60)" python3 "$repo/bench/kernel_times.py" --top 8 --batch 64 2>&1 | head -9 | tee -a "$k"
done
echo "== new, strip rows 32, a batch of 64" | tee -a "$k"
timeout "$(cap 30)" python3 "$repo/bench/kernel_times.py" --top 3 --batch 64 --strip-rows 32 2>&1 | head -4 | tee -a "$k"
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 150 330)" bash bench/device_run.sh tests -rf -x \
    -k "cuda and (test_fused or test_batch or test_vp_device or test_graph or test_detect)" 2>&1) | tail -4
for who in base new; do
  batches $who "$out/batch-$who.json" 60 250
done
echo "== one frame at ${SECONDS}s"
timeout "$(cap 70 180)" python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080,3840x2160 --reps 20 \
    --json "$out/gpu-frame.json" 2>&1 | head -9
echo "== one frame's kernels" | tee -a "$k"
timeout "$(cap 30 150)" python3 "$repo/bench/kernel_times.py" --top 14 2>&1 | head -15 | tee -a "$k"
for bd in 64 256; do
  echo "== VP block of $bd, one frame" | tee -a "$k"
  timeout "$(cap 25 150)" python3 "$repo/bench/kernel_times.py" --top 2 --vp-block-dim $bd 2>&1 | head -3 | tee -a "$k"
done
echo "== peers at ${SECONDS}s"
mkdir -p /tmp/peer/probe && cp "$repo"/bench/peers/gpu/*.py /tmp/peer/probe/ && \
  (cd /tmp/peer && timeout "$(cap 90 120)" python3 probe/gpu_peers.py > "$out/gpu-peers.log" 2>&1); tail -12 "$out/gpu-peers.log"
echo "== OpenCV on all cores, Warp CUDA: detect at ${SECONDS}s"
timeout "$(cap 90 60)" python3 -m vpaccel bench --sizes 576x324,1920x1080,3840x2160 --backends opencv-mt,warp-cuda \
    --stages detect --time 0.3 -q --out "$out/bench-detect.json" 2>&1 | tail -22
echo "== 1080p batches at ${SECONDS}s"
timeout "$(cap 60 40)" python3 "$repo/bench/batch_time.py" --sizes 1920x1080 --batches 64 --reps 3 --json "$out/batch-1080.json" 2>&1 | tail -1
echo "== soak of detect at ${SECONDS}s"
timeout "$(cap 200 5)" python3 "$repo/bench/soak.py" --frames 100000 --device cuda --every 10000 --md "$out/soak-detect.md" \
    > /dev/null 2>&1; cat "$out/soak-detect.md" 2>/dev/null
echo "done at ${SECONDS}s"
fi
if [ "$part" = s11c ]; then
# session 11's third call: blur_sobel_strip and blur_sobel_strip_edges (two launches, one loop)
# against bd977bb (devbase/), the fused and batch CUDA tests, batches, one frame
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
install_base
for who in new base; do
  echo "== $who: a batch of 64 at ${SECONDS}s" | tee -a "$out/kernels.md"
  PYTHONPATH=$(pp_of $who) timeout "$(cap 60)" python3 "$repo/bench/kernel_times.py" --top 8 --batch 64 2>&1 | head -9 | tee -a "$out/kernels.md"
done
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 120 150)" bash bench/device_run.sh tests -rf -x -k "cuda and (test_fused or test_batch)" 2>&1) | tail -4
for who in base new; do
  batches $who "$out/batch-$who.json" 60 40
done
echo "== one frame at ${SECONDS}s"
timeout "$(cap 40)" python3 "$repo/bench/gpu_frame.py" --sizes 576x324 --reps 20 --json "$out/gpu-frame.json" 2>&1 | sed -n 5p
echo "done at ${SECONDS}s"
fi
if [ "$part" = s11d ]; then
# session 11's last call: the host part's directions feature in one call a batch, the edge
# launch's strips of one row, against 56de06c (devbase/), batches alternating base/new twice
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
install_base
for er in 1 4 16; do
  echo "== edge rows $er, a batch of 64 at ${SECONDS}s" | tee -a "$out/kernels.md"
  timeout "$(cap 90 100)" python3 "$repo/bench/kernel_times.py" --top 6 --batch 64 --edge-rows $er 2>&1 | head -7 | tee -a "$out/kernels.md"
done
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 120 80)" bash bench/device_run.sh tests -rf -x -k "cuda and (test_fused or test_batch)" 2>&1) | tail -3
for rep in 1 2; do
  for who in base new; do
    batches $who "$out/batch-$who-$rep.json" 40 5
  done
done
echo "done at ${SECONDS}s"
fi
if [ "$part" = s11e ]; then
# session 11's closing call: the 1,000,000-frame batch soak and the parity run on the final tree
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
echo "== soak at ${SECONDS}s"
timeout "$(cap 170 20)" python3 "$repo/bench/soak.py" --frames ${SOAK_FRAMES:-1000000} --device cuda --api batch --batch 128 --chunk 64 \
    --on-device --every 50000 --progress --json "$out/soak-batch.json" --md "$out/soak-batch.md" > /dev/null 2> "$out/soak-progress.txt"
tail -2 "$out/soak-progress.txt"; cat "$out/soak-batch.md" 2>/dev/null
echo "== parity at ${SECONDS}s"
timeout "$(cap 150 3)" python3 "$repo/bench/parity.py" --frames ${PARITY_FRAMES:-1000} --json /tmp/logs/parity.json --md "$out/parity.md" \
    > /dev/null 2>&1; tail -8 "$out/parity.md" 2>/dev/null
echo "done at ${SECONDS}s"
fi
if [ "$part" = s12 ]; then
# session 12's changes, for the first H100 call after it (session 12 had no device time):
# the CUDA tests of the detector's paths, one frame at three sizes (the numpy frame's host
# copy on threads against one thread, the camera's Manhattan step now compiled), batches of
# numpy frames (threads against one thread), and, with devbase/ (8b87294), the camera path
# of the tree before: `vpaccel bench` detect with the render's camera, side by side
nvidia-smi --query-gpu=name,driver_version,clocks.sm --format=csv,noheader
install_base
echo "== CUDA tests at ${SECONDS}s"
(cd "$repo" && OUT=/tmp/logs timeout "$(cap 150 300)" bash bench/device_run.sh tests -rf -x \
    -k "cuda and (test_batch or test_detect or test_graph or test_hostcopy or test_vp_device or test_threads_warp)" 2>&1) | tail -4
echo "== one frame at ${SECONDS}s"
timeout "$(cap 90 200)" python3 "$repo/bench/gpu_frame.py" --sizes 576x324,1920x1080,3840x2160 --reps 20 \
    --json "$out/gpu-frame.json" 2>&1 | head -6
echo "== batches of numpy frames at ${SECONDS}s"
timeout "$(cap 80 110)" python3 "$repo/bench/batch_time.py" --sizes 576x324 --batches 64 --reps 5 \
    --json "$out/batch-new.json" 2>&1 | tail -1
for who in base new; do
  echo "== $who: detect with the camera at ${SECONDS}s"
  PYTHONPATH=$(pp_of $who) timeout "$(cap 50 5)" python3 -m vpaccel bench --sizes 576x324,1920x1080 \
      --backends warp-cuda --stages detect --time 0.3 -q --out "$out/bench-detect-$who.json" 2>&1 | tail -6
done
echo "done at ${SECONDS}s"
fi
