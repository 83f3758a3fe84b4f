#!/usr/bin/env bash
# Create .venv-peers/ (git-ignored) with the public peer `lu-vp-detect` (LSD + RANSAC,
# Xiaohu Lu et al., WACV 2017; Python port by Ray Phan) and its own dependencies.
#
# It lives apart from the project's environment on purpose: lu-vp-detect requires
# opencv-contrib-python, which clashes with the project's opencv-python-headless when both
# are installed in one environment (both provide the `cv2` module).
#
# Usage: bash bench/peers/setup_lu_vp_detect.sh [VENV_DIR]   (default: .venv-peers)
# Then:  bench/eval_accuracy.py ... --methods lu-vp-detect  (finds .venv-peers by itself)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="${1:-$here/../../.venv-peers}"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
"$venv/bin/python" -m pip install --quiet "lu-vp-detect==1.0.4" numpy opencv-contrib-python
"$venv/bin/python" - <<'PY'
import cv2, numpy, lu_vp_detect
print("lu-vp-detect ready:", "opencv", cv2.__version__, "numpy", numpy.__version__)
PY
