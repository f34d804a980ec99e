"""The loader without a working compiled library: the package still imports, says why
the library did not load, and runs the reference; EDGESTEREO_OPS_REQUIRE_NATIVE=1 makes
that an error. Each case runs in a fresh interpreter on a copy of the package."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import torch

import edgestereo_ops

PACKAGE = Path(edgestereo_ops.__file__).parent


@pytest.fixture
def copy(tmp_path):
    """A copy of edgestereo_ops without its compiled library (and without build info)."""
    dest = tmp_path / "edgestereo_ops"
    shutil.copytree(PACKAGE, dest, ignore=shutil.ignore_patterns("_C*.so", "_C*.pyd", "_build_info.py",
                                                                  "__pycache__"))
    assert not list(dest.glob("_C*"))
    return dest


def run(package_dir: Path, code: str, require: bool = False) -> subprocess.CompletedProcess:
    """`code` in a fresh interpreter that sees the copy (and torch), not the installed package."""
    env = {k: v for k, v in os.environ.items() if k != "EDGESTEREO_OPS_REQUIRE_NATIVE"}
    if require:
        env["EDGESTEREO_OPS_REQUIRE_NATIVE"] = "1"
    # -S: no site hooks, so the editable install's finder cannot pick the real package
    # (nor can the current directory: the copy's folder is the working directory).
    env["PYTHONPATH"] = os.pathsep.join([str(package_dir.parent), sysconfig.get_paths()["purelib"]])
    return subprocess.run([sys.executable, "-S", "-W", "always", "-c", code], env=env, cwd=package_dir.parent,
                          capture_output=True, text=True, timeout=120)


def test_reference_imports_without_the_library(copy):
    r = run(copy, "import edgestereo_ops.reference as r; print(r.__file__)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().startswith(str(copy))


def test_ops_fall_back_to_the_reference_with_one_warning(copy):
    code = (
        "import warnings, torch\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    import edgestereo_ops\n"
        "    from edgestereo_ops import reference\n"
        "x = torch.randn(1, 4, 2, 9, dtype=torch.float64, requires_grad=True)\n"
        "d = torch.rand(1, 1, 2, 9, dtype=torch.float64, requires_grad=True)\n"
        "assert torch.equal(edgestereo_ops.correlation1d(x, x, 3), reference.correlation1d(x, x, 3))\n"
        "assert torch.equal(edgestereo_ops.disparity_warp(x, d), reference.disparity_warp(x, d))\n"
        "assert torch.equal(edgestereo_ops.edge_aware_smoothness(d, d), reference.edge_aware_smoothness(d, d))\n"
        "edgestereo_ops.correlation1d(x, x, 3).sum().backward()\n"
        "assert not edgestereo_ops.native_available()\n"
        "msgs = [str(m.message) for m in w if m.category is edgestereo_ops.NativeUnavailableWarning]\n"
        "assert len(msgs) == 1, msgs\n"
        "print(msgs[0])\n"
    )
    r = run(copy, code)
    assert r.returncode == 0, r.stderr
    assert "edgestereo_ops._C is not built" in r.stdout
    assert "pure-torch reference" in r.stdout


def test_required_native_is_an_error(copy):
    r = run(copy, "import edgestereo_ops", require=True)
    assert r.returncode != 0
    assert "ImportError: edgestereo_ops._C is not built" in r.stderr
    assert "EDGESTEREO_OPS_REQUIRE_NATIVE" in r.stderr


def test_a_failed_load_says_why(copy):
    # A library that does not load (as one built for another torch does), with the build
    # information the build writes beside it.
    symbol = "_ZN5torch8autograd13_wrap_outputsEv"
    (copy / "_C.py").write_text(f"raise ImportError('_C.so: undefined symbol: {symbol}')\n")
    (copy / "_build_info.py").write_text(
        "TORCH_VERSION = '2.13.0'\nTORCH_TARGET_VERSION = '2.9.0'\nPLATFORM = 'linux-x86_64'\n")
    for require in (False, True):
        r = run(copy, "import edgestereo_ops; print(edgestereo_ops.native_error())", require=require)
        text = r.stdout + r.stderr
        assert f"undefined symbol: {symbol}" in text
        assert "built against torch 2.13.0 (for torch >= 2.9.0) on linux-x86_64" in text
        assert f"running torch {torch.__version__}" in text
        assert (r.returncode != 0) == require, text
