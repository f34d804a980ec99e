"""The coarse head of the ``small`` preset must be able to predict above its bias.

With ``disp_conv6``'s ReLU the initial disparity is ``bias + sum_c w_c relu(h_c)``: once every
``w_c < 0`` (what the 8-channel head of the shipped weights of 2026-12-17 settled to), no input
can raise it above the bias, and no gradient can either. ``head_relu=False`` (the preset's now)
makes it affine in the BN'd features. Old checkpoints (no ``head_relu`` in their configuration)
keep the ReLU they were trained with.
"""
import pytest
import torch

from edgestereo.model import EdgeStereo, full_config
from edgestereo.training.stages import constant_init_coarse


def _coarse_with_negative_weights(model):
    constant_init_coarse(model, 40.0)  # bias 10 px at 1/4
    conv = model.decoder.disp_4[0]
    with torch.no_grad():
        conv.weight.fill_(-0.1)
    model.eval()
    g = torch.Generator().manual_seed(0)
    left, right = torch.rand(2, 3, 32, 64, generator=g), torch.rand(2, 3, 32, 64, generator=g)
    with torch.no_grad():
        return model(left, right)["disparities"][0], float(conv.bias)


def test_small_coarse_head_is_not_capped_by_its_bias():
    torch.manual_seed(0)
    # The head alone (without the preset's soft-argmax prior, which would lift the output anyway).
    d, bias = _coarse_with_negative_weights(EdgeStereo.small(coarse_prior=False))
    assert float(d.max()) > bias + 0.1, "the coarse disparity cannot exceed the head's bias"


def test_with_the_relu_the_coarse_head_is_capped():
    # What the test above guards against (Table 1's head, kept for the paper's width and for old checkpoints).
    torch.manual_seed(0)
    d, bias = _coarse_with_negative_weights(EdgeStereo.small(head_relu=True, coarse_prior=False))
    assert float(d.max()) <= bias + 1e-6


def test_old_configurations_keep_the_relu():
    old = {"pyramid": "RP_4", "max_disp": 48, "use_edge": True, "width": 0.25, "blocks": [1, 1, 2, 1]}
    assert full_config(old)["head_relu"] is True
    assert isinstance(EdgeStereo(**full_config(old)).decoder.disp_conv6[2], torch.nn.ReLU)
    assert EdgeStereo.small().config["head_relu"] is False
    assert EdgeStereo().config["head_relu"] is True  # the paper's model: Table 1


def test_head_relu_is_checked():
    with pytest.raises(TypeError, match="head_relu"):
        EdgeStereo.tiny(head_relu="no")
