#!/usr/bin/env bash
# Cross-version test of the stable-ABI wheel: builds the wheel once against the torch
# of the build interpreter (the project's pin, torch 2.13.0), installs that wheel
# without rebuilding into a fresh virtual environment with another torch, and runs
# the op tests there against the installed package (not the source tree).
#
#   bash tests/cross_version.sh          PYTHON=... (build interpreter, default .venv)
#                                        TORCH_OTHER=2.14.1 (the torch to test under)
#
# torch 2.14.1 is a CUDA build (~5.5 GB, from this machine's disk) that runs on the CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)
start=$(date +%s)

PYTHON=${PYTHON:-$repo/.venv/bin/python}
TORCH_BUILD=${TORCH_BUILD:-2.13.0}
TORCH_OTHER=${TORCH_OTHER:-2.14.1}
work=$repo/build/cross_version
rm -rf "$work"
mkdir -p "$work/dist" "$work/tests"

built=$("$PYTHON" -c "import torch; print(torch.__version__.split('+')[0])")
[ "$built" = "$TORCH_BUILD" ] || { echo "cross_version: $PYTHON has torch $built, not $TORCH_BUILD"; exit 1; }

echo "cross_version: building the wheel against torch $built"
MAX_JOBS=${MAX_JOBS:-2} "$PYTHON" -m pip wheel -q --no-build-isolation --no-deps -w "$work/dist" . \
  >"$work/build.txt" 2>&1 || { tail -n 40 "$work/build.txt"; echo "cross_version: build failed"; exit 1; }
wheel=$(ls "$work"/dist/edgestereo-*.whl)
case "$wheel" in
  *-cp39-abi3-*) ;;
  *) echo "cross_version: $wheel is not a cp39-abi3 wheel"; exit 1 ;;
esac
echo "cross_version: $(basename "$wheel")"

echo "cross_version: a fresh venv with torch $TORCH_OTHER"
"$PYTHON" -m venv "$work/venv"
venv=$work/venv/bin
"$venv/pip" install -q "torch==$TORCH_OTHER" numpy pytest pytest-benchmark \
  >"$work/install.txt" 2>&1 || { tail -n 20 "$work/install.txt"; exit 1; }
"$venv/pip" install -q --no-deps "$wheel" >>"$work/install.txt" 2>&1 \
  || { tail -n 20 "$work/install.txt"; exit 1; }

# The tests run from a copy, so that the source tree's edgestereo_ops (and its
# in-place _C) cannot be imported instead of the installed wheel.
cp -r tests/*.py "$work/tests/"
cp pyproject.toml "$work/"
cd "$work"
"$venv/python" - "$TORCH_OTHER" <<'EOF'
import sys
import torch
import edgestereo_ops
from edgestereo_ops import _build_info as info
assert torch.__version__.split("+")[0] == sys.argv[1], torch.__version__
assert "/venv/" in edgestereo_ops.__file__, edgestereo_ops.__file__
print(f"cross_version: torch {torch.__version__} runs edgestereo_ops built against torch "
      f"{info.TORCH_VERSION} (target {info.TORCH_TARGET_VERSION}), path {edgestereo_ops.cpu_capability()}")
EOF
export EDGESTEREO_OPS_REQUIRE_NATIVE=1
status=0
# test_half's model test needs the train extra (Pillow), which this venv does not have.
"$venv/python" -m pytest -q -p no:cacheprovider tests/test_correlation.py tests/test_warp.py \
  tests/test_smoothness.py tests/test_output_cache.py tests/test_half.py \
  --deselect tests/test_half.py::test_edgestereo_forward_backward_under_autocast || status=$?
echo "cross_version: finished in $(( $(date +%s) - start )) s"
exit $status
