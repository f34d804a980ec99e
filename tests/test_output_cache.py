"""The cache of large output buffers (csrc/output_cache.h): reused buffers give the
same results as fresh ones, the limit and empty_output_cache() are honoured."""
import os
import subprocess
import sys

import pytest
import torch

import edgestereo_ops
from conftest import assert_close
from edgestereo_ops import reference


@pytest.fixture
def cache_limit():
    previous = edgestereo_ops.set_output_cache_limit(256 << 20)
    edgestereo_ops.empty_output_cache()
    yield
    edgestereo_ops.set_output_cache_limit(previous)


def _inputs(seed):
    g = torch.Generator().manual_seed(seed)
    # out [1, 97, 48, 256] float32 = 4.8 MB: above the cache's 4 MiB threshold.
    return torch.randn(1, 3, 48, 256, generator=g), torch.randn(1, 3, 48, 256, generator=g)


def test_reused_buffer_holds_only_the_new_result(cache_limit):
    a = edgestereo_ops.correlation1d(*_inputs(0), 96)
    first = a.clone()
    del a  # its buffer goes to the cache
    before = edgestereo_ops.output_cache_info()
    assert before["cached_buffers"] == 1 and before["cached_bytes"] >= first.numel() * 4
    left, right = _inputs(1)
    b = edgestereo_ops.correlation1d(left, right, 96)
    after = edgestereo_ops.output_cache_info()
    assert after["hits"] == before["hits"] + 1 and after["cached_buffers"] == 0
    assert_close(b, reference.correlation1d(left, right, 96))
    assert not torch.equal(b, first)


def test_gradients_and_warp_through_the_cache(cache_limit):
    feats = torch.randn(1, 16, 128, 640, dtype=torch.float64, requires_grad=True)  # 10.5 MB
    disp = (torch.rand(1, 1, 128, 640, dtype=torch.float64) * 20).requires_grad_()
    for _ in range(3):  # the second and third calls reuse the first call's buffers
        out = edgestereo_ops.disparity_warp(feats, disp)
        gf, gd = torch.autograd.grad(out.square().sum(), (feats, disp))
        ref = reference.disparity_warp(feats, disp)
        rf, rd = torch.autograd.grad(ref.square().sum(), (feats, disp))
        torch.testing.assert_close(out, ref)
        torch.testing.assert_close(gf, rf)
        torch.testing.assert_close(gd, rd)
        del out, gf, gd
    assert edgestereo_ops.output_cache_info()["hits"] >= 2


def test_limit_zero_keeps_nothing_and_empty_releases(cache_limit):
    edgestereo_ops.correlation1d(*_inputs(0), 96)
    assert edgestereo_ops.output_cache_info()["cached_buffers"] == 1
    edgestereo_ops.empty_output_cache()
    assert edgestereo_ops.output_cache_info()["cached_bytes"] == 0
    assert edgestereo_ops.set_output_cache_limit(0) == 256 << 20
    edgestereo_ops.correlation1d(*_inputs(0), 96)
    info = edgestereo_ops.output_cache_info()
    assert info["cached_buffers"] == 0 and info["limit_bytes"] == 0


def test_oldest_buffers_are_evicted_at_the_limit(cache_limit):
    left, right = _inputs(0)
    nbytes = 97 * 48 * 256 * 4
    edgestereo_ops.set_output_cache_limit(nbytes + nbytes // 2)  # room for one buffer
    a = edgestereo_ops.correlation1d(left, right, 96)
    b = edgestereo_ops.correlation1d(left, right, 96)
    del a, b
    info = edgestereo_ops.output_cache_info()
    assert info["cached_buffers"] == 1 and info["cached_bytes"] <= info["limit_bytes"]


def test_small_outputs_bypass_the_cache(cache_limit):
    before = edgestereo_ops.output_cache_info()
    edgestereo_ops.correlation1d(torch.randn(1, 3, 8, 16), torch.randn(1, 3, 8, 16), 4)
    info = edgestereo_ops.output_cache_info()
    assert info["cached_buffers"] == 0
    assert (info["hits"], info["misses"]) == (before["hits"], before["misses"])


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1"])
def test_bad_limit(bad):
    with pytest.raises(ValueError, match="nbytes: expected an int >= 0"):
        edgestereo_ops.set_output_cache_limit(bad)


def test_environment_variable():
    code = "import edgestereo_ops as e; print(e.output_cache_info()['limit_bytes'])"
    env = dict(os.environ)  # (keeps PYTHONPATH / LD_PRELOAD of a sanitizer run)
    out = subprocess.run([sys.executable, "-c", code], env={**env, "EDGESTEREO_OPS_CACHE_MB": "3"},
                         capture_output=True, text=True, check=True)
    assert int(out.stdout) == 3 << 20
    bad = subprocess.run([sys.executable, "-c", code], env={**env, "EDGESTEREO_OPS_CACHE_MB": "lots"},
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "EDGESTEREO_OPS_CACHE_MB: expected a whole number" in bad.stderr
