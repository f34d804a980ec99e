"""Builds edgestereo_ops._C from csrc/ with torch's C++ extension tooling.

Use `pip install --no-build-isolation .` so the extension is compiled against the
torch already installed (build isolation would download another one).
"""
import glob
import os

import torch
from setuptools import setup
from torch.utils.cpp_extension import BuildExtension, CppExtension

HERE = os.path.dirname(os.path.abspath(__file__))

# Share torch's OpenMP thread pool (at::parallel_for is only parallel when our own
# code is compiled with -fopenmp), and only when torch itself was built with it.
openmp = ["-fopenmp"] if "OpenMP" in torch.__config__.parallel_info() else []

# No -march=native: each kernel_<isa>.cpp selects its ISA with `#pragma GCC target`
# and the path is chosen at run time (csrc/isa.cpp).
cxx_flags = ["-O3", "-fno-math-errno", "-Wall", "-Wno-unknown-pragmas", *openmp]
if os.environ.get("EDGESTEREO_SANITIZE"):
    # ASan + UBSan build for the memory-safety test run (see .ci/run).
    # (Output cache off by default there: each buffer is freed at once, so a use after
    # free is caught.)
    cxx_flags += ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g",
                  "-DEDGESTEREO_NO_OUTPUT_CACHE"]

sources = sorted(glob.glob(os.path.join("csrc", "**", "*.cpp"), recursive=True))

setup(
    ext_modules=[
        CppExtension(
            "edgestereo_ops._C",
            sources,
            include_dirs=[os.path.join(HERE, "csrc")],
            extra_compile_args={"cxx": cxx_flags},
            extra_link_args=openmp
            + (["-fsanitize=address,undefined"] if os.environ.get("EDGESTEREO_SANITIZE") else []),
        )
    ],
    cmdclass={"build_ext": BuildExtension.with_options(use_ninja=True)},
)
