#!/usr/bin/env bash
# Memory-safety run: builds the extension with AddressSanitizer + UndefinedBehavior-
# Sanitizer (EDGESTEREO_SANITIZE=1, see setup.py) in a copy of the source tree, so the
# normal build is left alone, then runs the given test files (default: the warp
# tests) against that build. Any ASan/UBSan report, or a failing test, fails the run.
#
#   bash tests/sanitize.sh [tests/test_x.py ...]      PYTHON=... to pick the interpreter
#
# Python itself is not instrumented, so libasan is preloaded; torch's tensors then come
# from ASan's malloc and have redzones, which is what catches a kernel reading or
# writing outside a tensor. Leak checking is off (CPython keeps objects alive by design).
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

if [ -z "${PYTHON:-}" ]; then
  if [ -x .venv/bin/python ]; then PYTHON=$repo/.venv/bin/python; else PYTHON=python3; fi
fi
tests=("$@")
[ ${#tests[@]} -gt 0 ] || tests=(tests/test_warp.py)

# The copy lives in build/sanitize (ignored by git) and keeps its object files, so a
# rerun recompiles only what changed: sources are copied with their mtimes (cp -p).
src=$repo/build/sanitize
logs=$(mktemp -d "${TMPDIR:-/tmp}/edgestereo-sanitize.XXXXXX")
trap 'rm -rf "$logs"' EXIT
mkdir -p "$src"
find "$src" -mindepth 1 -maxdepth 1 ! -name build -exec rm -rf {} +
# The sources as git sees them (tracked and new files, not build products).
git ls-files -z --cached --others --exclude-standard | xargs -0 cp -p --parents -t "$src"

# Only the SIMD paths this CPU runs (the others could not be tested here): the paths
# the installed build reports, or every path when none is installed. EDGESTEREO_ISAS
# set by the caller wins.
if [ -z "${EDGESTEREO_ISAS:-}" ]; then
  EDGESTEREO_ISAS=$(cd /tmp && "$PYTHON" -c \
    "import edgestereo_ops as eo; print(','.join(eo.supported_cpu_capabilities()))" 2>/dev/null || true)
fi
export EDGESTEREO_ISAS
echo "sanitize: building the ASan+UBSan extension in $src (paths: ${EDGESTEREO_ISAS:-all})"
(cd "$src" && EDGESTEREO_SANITIZE=1 MAX_JOBS=2 "$PYTHON" setup.py -q build_ext --inplace \
  >"$logs/build.txt" 2>&1) || { tail -n 40 "$logs/build.txt"; echo "sanitize: build failed"; exit 1; }

libasan=$(g++ -print-file-name=libasan.so)
libstdcxx=$(g++ -print-file-name=libstdc++.so.6)
[ -f "$libasan" ] || { echo "sanitize: libasan.so not found (g++ -print-file-name)"; exit 1; }

ext=$(ls "$src"/edgestereo_ops/_C*.so)
ldd "$ext" | grep libasan >/dev/null || { echo "sanitize: $ext is not linked with libasan"; exit 1; }

# libstdc++ too: ASan's __cxa_throw interceptor must find it at start-up (a C++
# exception, e.g. a TORCH_CHECK error, otherwise aborts in the interceptor).
export LD_PRELOAD="$libasan $libstdcxx"
export ASAN_OPTIONS=detect_leaks=0:halt_on_error=1:log_path=$logs/asan
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1:log_path=$logs/ubsan
export PYTHONPATH=$src

# The tests must import the instrumented build, not the installed one.
imported=$(cd "$src" && "$PYTHON" -c "import edgestereo_ops._C as m; print(m.__file__)")
[ "$imported" = "$ext" ] || { echo "sanitize: imported $imported instead of $ext"; exit 1; }

status=0
(cd "$src" && "$PYTHON" -m pytest -q -p no:cacheprovider -m "not slow" "${tests[@]}") || status=$?

reports=$(ls "$logs"/asan.* "$logs"/ubsan.* 2>/dev/null || true)
if [ -n "$reports" ]; then
  for r in $reports; do echo "=== $r"; cat "$r"; done
  echo "sanitize: FAILED, sanitizer reports above"
  exit 1
fi
if [ $status -ne 0 ]; then
  echo "sanitize: FAILED, tests failed (exit $status)"
  exit $status
fi
echo "sanitize: OK, no sanitizer report (${tests[*]})"
