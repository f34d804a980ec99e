#!/usr/bin/env bash
# The package on aarch64 Linux, under emulation: an aarch64 CPython (Debian's arm64
# python3.11 packages unpacked into a sysroot with dpkg -x) runs under
# qemu-aarch64-static with torch, numpy and pytest for aarch64; it builds the
# extension (setup.py under the emulated interpreter, so the build sees an aarch64
# machine and aarch64 torch; the compiler is Debian's aarch64-linux-gnu-g++, run
# natively), then runs the op tests on every SIMD path the aarch64 build has.
# Emulation proves correctness, not speed.
#
#   bash tests/aarch64.sh [pytest args]    (root: installs the apt packages it needs)
#   TORCH_AARCH64=2.10.0                   the aarch64 torch (a CPU build on PyPI)
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)
start=$(date +%s)

TORCH_AARCH64=${TORCH_AARCH64:-2.10.0}
HOST_PYTHON=${HOST_PYTHON:-$repo/.venv/bin/python}
work=$repo/build/aarch64
sysroot=$work/sysroot
site=$work/site
mkdir -p "$work"

# 1. Tools: the emulator and the cross compiler (Debian packages).
if ! command -v qemu-aarch64-static >/dev/null || ! command -v aarch64-linux-gnu-g++ >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-user-static g++-aarch64-linux-gnu >/dev/null
fi

# 2. An aarch64 CPython 3.11 in a sysroot, from Debian's arm64 packages (and the C/C++
# runtime it and torch link against).
debs=(libc6 libgcc-s1 libstdc++6 python3.11-minimal libpython3.11-minimal libpython3.11-stdlib
      libpython3.11-dev zlib1g libexpat1 libffi8 libssl3 libbz2-1.0 liblzma5 libuuid1
      libsqlite3-0 libncursesw6 libtinfo6 libreadline8 libcrypt1 libnsl2 libtirpc3 libdb5.3
      libgssapi-krb5-2 libkrb5-3 libk5crypto3 libkrb5support0 libcom-err2 libkeyutils1)
if [ ! -x "$sysroot/usr/bin/python3.11" ]; then
  if ! dpkg --print-foreign-architectures | grep -qx arm64; then dpkg --add-architecture arm64; fi
  apt-get update -qq
  rm -rf "$work/debs" "$sysroot"
  mkdir -p "$work/debs" "$sysroot"
  (cd "$work/debs" && apt-get download -qq "${debs[@]/%/:arm64}" 2>/dev/null)
  for deb in "$work"/debs/*.deb; do dpkg -x "$deb" "$sysroot"; done
fi
py=("qemu-aarch64-static" -L "$sysroot" "$sysroot/usr/bin/python3.11")

# 3. aarch64 wheels of torch (a CPU build), numpy, pytest and setuptools, installed by
# the host's pip into a directory the emulated interpreter puts on its path. torch
# without its dependencies: pip evaluates their markers for the host (x86-64), which
# would ask for CUDA packages; its pure-Python dependencies are listed instead.
if [ ! -f "$site/.torch-$TORCH_AARCH64" ]; then
  rm -rf "$site"
  target=(--target "$site" --implementation cp --python-version 3.11 --only-binary=:all:
          --platform manylinux_2_28_aarch64 --platform manylinux2014_aarch64)
  { "$HOST_PYTHON" -m pip install -q "${target[@]}" --no-deps "torch==$TORCH_AARCH64" &&
    "$HOST_PYTHON" -m pip install -q "${target[@]}" filelock typing-extensions sympy networkx \
      jinja2 fsspec numpy pytest pytest-benchmark setuptools wheel pybind11; } >"$work/pip.txt" 2>&1 \
    || { grep -v "^WARNING" "$work/pip.txt" | tail -n 20; exit 1; }
  touch "$site/.torch-$TORCH_AARCH64"
fi

# 4. Build: a copy of the sources as git sees them, compiled in place (object files are
# kept between runs). The compiler and ninja are host programs the emulated build runs.
src=$work/src
mkdir -p "$src" "$work/bin" "$work/include/aarch64-linux-gnu"
find "$src" -mindepth 1 -maxdepth 1 ! -name build -exec rm -rf {} +
git ls-files -z --cached --others --exclude-standard | xargs -0 cp -p --parents -t "$src"
ln -sf "$(dirname "$HOST_PYTHON")/ninja" "$work/bin/ninja"
# Debian's pyconfig.h includes <aarch64-linux-gnu/python3.11/pyconfig.h>.
ln -sfn "$sysroot/usr/include/aarch64-linux-gnu/python3.11" "$work/include/aarch64-linux-gnu/python3.11"
export PYTHONPATH=$site PATH=$work/bin:$PATH CPATH=$work/include
export CC=aarch64-linux-gnu-gcc CXX=aarch64-linux-gnu-g++ MAX_JOBS=${MAX_JOBS:-2}
echo "aarch64: building the extension against torch $TORCH_AARCH64 (aarch64, emulated python)"
(cd "$src" && "${py[@]}" setup.py -q build_ext --inplace >"$work/build.txt" 2>&1) \
  || { tail -n 40 "$work/build.txt"; echo "aarch64: build failed"; exit 1; }
ext=$(ls "$src"/edgestereo_ops/_C*.so)
file "$ext" | grep -q "ARM aarch64" || { file "$ext"; echo "aarch64: $ext is not an aarch64 library"; exit 1; }

# 5. The op tests, on every path this build has (the isa fixture skips the others).
export PYTHONPATH=$src:$site EDGESTEREO_OPS_REQUIRE_NATIVE=1
(cd "$src" && ES_SRC=$src "${py[@]}" - <<'EOF'
import os
import platform
import torch
import edgestereo_ops
from edgestereo_ops import _build_info as info
print(f"aarch64: {platform.machine()}, torch {torch.__version__}, built against torch "
      f"{info.TORCH_VERSION} ({info.PLATFORM}), paths: best {edgestereo_ops.best_cpu_capability()}")
assert platform.machine() == "aarch64", platform.machine()
assert edgestereo_ops.__file__.startswith(os.environ["ES_SRC"]), edgestereo_ops.__file__
EOF
)
status=0
# test_half's model test needs the train extra (Pillow), which the aarch64 site lacks.
(cd "$src" && "${py[@]}" -m pytest -q -p no:cacheprovider -m "not slow" \
  tests/test_correlation.py tests/test_warp.py tests/test_smoothness.py tests/test_half.py \
  --deselect tests/test_half.py::test_edgestereo_forward_backward_under_autocast "$@") || status=$?
echo "aarch64: finished in $(( $(date +%s) - start )) s"
exit $status
