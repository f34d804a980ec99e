"""Builds edgestereo_ops._C from csrc/ on torch's stable C++ ABI.

Use `pip install --no-build-isolation .` (or `pip wheel --no-build-isolation --no-deps .`)
so the extension is compiled against the torch already installed (build isolation
would download another one). The result loads into any torch >= TORCH_TARGET below
and any CPython >= 3.9 (one abi3 wheel per platform); the build writes
edgestereo_ops/_build_info.py saying what it was built against.
"""
import glob
import os
import platform
import sysconfig

import pybind11
import torch
from setuptools import Extension, setup
from torch.utils.cpp_extension import BuildExtension, include_paths, library_paths

HERE = os.path.dirname(os.path.abspath(__file__))

# The oldest torch the extension loads into. 2.10 is the first whose stable ABI
# passes `str` and `int[]` arguments (our schemas have both) and has parallel_for /
# get_num_threads on torch's own thread pool (so torch.set_num_threads applies);
# 2.9 has none of the three. The output cache's from_blob-with-deleter is 2.11: it
# is looked up at load time (csrc/output_cache.cpp), so under 2.10 the cache is off.
TORCH_TARGET = (2, 10)
TORCH_TARGET_VERSION = f"0x{TORCH_TARGET[0]:02x}{TORCH_TARGET[1]:02x}000000000000"
# The CPython limited API of the project's minimum, 3.9: one build for every CPython
# >= 3.9. (torch's build helper would define its own minimum, 3.10; csrc/python_api.h
# sets this one.)
PY_LIMITED_API = "0x03090000"
PY_LIMITED_TAG = "cp39"

# Kernel files compiled per architecture: csrc/simd/kernels_<isa>.cpp (every op's
# kernels for one SIMD path) for the ISAs of the machine being built for (the others,
# e.g. immintrin.h code, do not compile there). Every other source,
# kernels_portable.cpp included, is compiled everywhere.
MACHINE = platform.machine().lower()
ARCH = {"x86_64": "x86", "amd64": "x86", "aarch64": "arm", "arm64": "arm"}.get(MACHINE, MACHINE)
ISA_ARCH = {"avx2": "x86", "avx512": "x86", "neon": "arm"}


# EDGESTEREO_ISAS=portable,avx2 (a comma list) builds only those paths (portable always):
# the sanitizer run (tests/sanitize.sh) builds only the paths its CPU can run, which
# halves its build. The shipped build compiles every path of the architecture; a path
# left out reads as unsupported at run time (csrc/isa.h).
_requested = os.environ.get("EDGESTEREO_ISAS", "").strip()
SELECTED = ({name.strip() for name in _requested.split(",") if name.strip()} | {"portable"}
            if _requested else set(ISA_ARCH) | {"portable"})
_unknown = SELECTED - set(ISA_ARCH) - {"portable"}
if _unknown:
    raise SystemExit(f"EDGESTEREO_ISAS: expected names from {sorted(ISA_ARCH)} and 'portable', "
                     f"got {sorted(_unknown)}")
if "avx512" in SELECTED and "avx2" not in SELECTED:
    # The x86 paths are ordered (a CPU with avx512 runs avx2): what runs is always a prefix.
    raise SystemExit("EDGESTEREO_ISAS: avx512 needs avx2 in the build too")
LEFT_OUT = sorted(isa for isa, arch in ISA_ARCH.items() if arch == ARCH and isa not in SELECTED)


def wanted(path: str) -> bool:
    name = os.path.splitext(os.path.basename(path))[0]
    isa = name[len("kernels_"):] if name.startswith("kernels_") else None
    return isa not in ISA_ARCH or (ISA_ARCH[isa] == ARCH and isa in SELECTED)


sources = sorted(p for p in glob.glob(os.path.join("csrc", "**", "*.cpp"), recursive=True)
                 if wanted(p))

# No -march=native: each kernels_<isa>.cpp selects its ISA with `#pragma GCC target`
# and the path is chosen at run time (csrc/isa.cpp). No -fopenmp: threads come from
# torch's pool through the stable ABI.
cxx_flags = [
    "-O3", "-fno-math-errno", "-Wall", "-Wno-unknown-pragmas", "-fvisibility=hidden",
    f"-DTORCH_TARGET_VERSION={TORCH_TARGET_VERSION}",
    f"-DEDGESTEREO_PY_LIMITED_API={PY_LIMITED_API}",
]
cxx_flags += [f"-DES_WITHOUT_{isa.upper()}" for isa in LEFT_OUT]
link_flags = []
if os.environ.get("EDGESTEREO_SANITIZE"):
    # ASan + UBSan build for the memory-safety test run (see .ci/run).
    # (Output cache off by default there: each buffer is freed at once, so a use after
    # free is caught.)
    # -O1 (ASan's advice): half the compile time of -O3 for the same reports.
    cxx_flags = [flag for flag in cxx_flags if flag != "-O3"]
    cxx_flags += ["-O1", "-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g",
                  "-DEDGESTEREO_NO_OUTPUT_CACHE"]
    link_flags += ["-fsanitize=address,undefined"]


def write_build_info() -> None:
    """edgestereo_ops/_build_info.py (git-ignored): read by the loader to explain a
    failed load (which torch the library was built against, which it needs)."""
    info = {
        "TORCH_VERSION": torch.__version__,
        "TORCH_TARGET_VERSION": f"{TORCH_TARGET[0]}.{TORCH_TARGET[1]}",
        "PLATFORM": sysconfig.get_platform(),
        "MACHINE": MACHINE,
        "ISAS_LEFT_OUT": LEFT_OUT,
        "PYTHON_ABI": f"{PY_LIMITED_TAG}-abi3",
    }
    lines = ['"""Written by setup.py at build time: what edgestereo_ops._C was built for."""']
    lines += [f"{key} = {value!r}" for key, value in info.items()]
    with open(os.path.join(HERE, "edgestereo_ops", "_build_info.py"), "w") as f:
        f.write("\n".join(lines) + "\n")


def remove_stale_builds() -> None:
    """An in-place build of an older version left _C.cpython-3XX-*.so beside the new
    _C.abi3.so, and CPython prefers the version-tagged file: remove it."""
    for path in glob.glob(os.path.join(HERE, "edgestereo_ops", "_C.cpython-*")):
        os.remove(path)


write_build_info()
remove_stale_builds()

setup(
    ext_modules=[
        Extension(
            "edgestereo_ops._C",
            sources,
            # pybind11's headers before torch's copy (csrc/common.cpp says why).
            include_dirs=[os.path.join(HERE, "csrc"), pybind11.get_include(), *include_paths()],
            library_dirs=library_paths(),
            # The stable ABI's C functions all live in libtorch_cpu.
            libraries=["torch_cpu"],
            language="c++",
            extra_compile_args={"cxx": cxx_flags},
            extra_link_args=link_flags,
            py_limited_api=True,
        )
    ],
    cmdclass={"build_ext": BuildExtension.with_options(use_ninja=True)},
    options={"bdist_wheel": {"py_limited_api": PY_LIMITED_TAG}},
)
