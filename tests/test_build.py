"""The build itself: one abi3 library on torch's stable C ABI, and its build-info file.

The stable ABI is what lets one wheel load into every torch >= TORCH_TARGET_VERSION
(tests/cross_version.sh runs the op tests under another torch); here, cheaply, the
library is checked to need nothing of torch but the C shim's functions: a C++ symbol
of torch (c10::, at::, torch::) would tie it to the exact torch it was built against.
"""
from __future__ import annotations

import importlib
import os
import shutil
import subprocess

import pytest
import torch

import edgestereo_ops


def _library() -> str:
    return importlib.import_module("edgestereo_ops._C").__file__


def test_one_library_for_every_cpython():
    assert _library().endswith("_C.abi3.so"), _library()


def test_build_info():
    from edgestereo_ops import _build_info as info

    assert info.TORCH_TARGET_VERSION == "2.10"
    assert info.TORCH_VERSION  # the torch the library was compiled against
    assert info.PLATFORM and info.PYTHON_ABI == "cp39-abi3"


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs nm (binutils)")
def test_only_the_stable_c_abi_of_torch_is_used():
    out = subprocess.run(["nm", "-D", "--undefined-only", _library()], check=True,
                         capture_output=True, text=True).stdout
    names = [line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()]
    cxx_torch = [n for n in names if n.startswith(("_ZN3c10", "_ZN2at", "_ZN5torch", "_ZNK3c10",
                                                   "_ZNK2at", "_ZNK5torch"))]
    assert not cxx_torch, f"C++ symbols of torch referenced: {cxx_torch[:5]}"
    torch_c = [n for n in names if n.startswith(("aoti_torch_", "torch_"))]
    assert "torch_parallel_for" in torch_c and "torch_library_impl" in torch_c
    lib_dir = os.path.join(os.path.dirname(torch.__file__), "lib")
    needed = subprocess.run(["readelf", "-d", _library()], check=True, capture_output=True,
                            text=True).stdout if shutil.which("readelf") else ""
    assert "libtorch_python" not in needed and "libc10.so" not in needed, needed
    assert os.path.exists(os.path.join(lib_dir, "libtorch_cpu.so"))


def test_output_cache_is_available_under_this_torch():
    # torch >= 2.11 has from_blob with a deleter (the project's pin is 2.13).
    major, minor = (int(v) for v in torch.__version__.split(".")[:2])
    if (major, minor) < (2, 11):
        pytest.skip("the output cache needs torch >= 2.11")
    assert edgestereo_ops.output_cache_info()["limit_bytes"] > 0 or \
        os.environ.get("EDGESTEREO_OPS_CACHE_MB") == "0"
