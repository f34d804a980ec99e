"""The EdgeStereo network: Table 1 fidelity, shapes on odd sizes, gradients, padding, errors.

Runs on the reference op backend (the native one is compared with it in
test_model_backend.py). Inputs are small: the whole file takes well under a minute.
"""
from __future__ import annotations

import math
import subprocess
import sys

import pytest
import torch
import torch.nn as nn

from edgestereo.model import EdgeStereo, full_config, tiny_config
from edgestereo.model.__main__ import main as model_cli
from edgestereo.model.__main__ import parameter_report
from edgestereo.model.layers import Add, Concat, ConvBlock, DeconvBlock, upsample



pytestmark = pytest.mark.usefixtures("one_thread")


H, W = 64, 96  # the Table 1 input: a multiple of 8 (no padding), not square

# Table 1, RP_2, width 1: (name, streams, C_in, input scale, C_out, output scale, kernel).
# "streams" 2 = one call on the left and right images batched together (shared weights);
# scale s means H / s x W / s; kernel "-" for layers without one.
STEM = [
    ("conv1_1", 2, 3, 1, 64, 2, 3),
    ("conv1_2", 2, 64, 2, 64, 2, 3),
    ("conv1_3", 2, 64, 2, 128, 2, 3),
]
EDGE = (
    [("max_pool1", 1, 128, 2, 128, 4, "-")]
    + [(f"conv2_{i}", 1, 128 if i == 1 else 256, 4, 256, 4, "-") for i in range(1, 4)]
    + [(f"conv3_{i}", 1, 256 if i == 1 else 512, 4 if i == 1 else 8, 512, 8, "-")
       for i in range(1, 5)]
    + [(f"conv4_{i}", 1, 512 if i == 1 else 1024, 8, 1024, 8, "-") for i in range(1, 7)]
)
# The side branches, Table 1's names (conv1_3_edge_1 ... conv4_6_edge_i) and our RCF side score.
SIDE_TAPS = ["conv1_3", "conv2_3", "conv3_4", "conv4_6"]
for tap, (cin, s) in zip(SIDE_TAPS, [(128, 2), (256, 4), (512, 8), (1024, 8)]):
    EDGE += [(f"{tap}_edge_1", 1, cin, s, 64, s, 3),
             (f"{tap}_edge", 1, 64, s, 32, s, 3)]
    if s > 2:
        EDGE += [(f"{tap}_edge_i", 1, 32, s, 32, 2, "-")]
    EDGE += [(f"{tap}_edge_score", 1, 32, 2, 1, 2, 1)]
EDGE += [
    ("conv_edge", 1, 128, 2, 128, 2, 1),
    ("edge_score", 1, 128, 2, 1, 2, 1),
    ("edge_map", 1, 1, 2, 1, 2, "-"),
]
MATCHING = [
    ("conv_trans", 2, 128, 2, 128, 2, 3),
    ("corr_1d", 1, 128, 2, 97, 2, "-"),
    ("pool_corr", 1, 225, 2, 225, 4, "-"),
    ("conv_edge_trans", 1, 128, 2, 64, 4, 3),
    ("hybrid_feature", 1, 289, 4, 289, 4, "-"),
]
ENCODER = (
    [(f"res2_{i}", 1, 289 if i == 1 else 256, 4, 256, 4, "-") for i in range(1, 4)]
    + [(f"res3_{i}", 1, 256 if i == 1 else 512, 4 if i == 1 else 8, 512, 8, "-")
       for i in range(1, 5)]
    + [(f"res4_{i}", 1, 512 if i == 1 else 1024, 8, 1024, 8, "-") for i in range(1, 7)]
    + [(f"res5_{i}", 1, 1024 if i == 1 else 2048, 8, 2048, 8, "-") for i in range(1, 4)]
    + [("disp_conv5_4", 1, 2048, 8, 512, 8, 3)]
)
DECODER = [
    ("disp_deconv1", 1, 512, 8, 256, 4, 3),
    ("disp_deconv2", 1, 256, 4, 128, 2, 3),
    ("disp_conv6", 1, 128, 2, 32, 2, 3),
    ("disp_2", 1, 32, 2, 1, 2, 3),
]
RP1 = [
    ("disp_ref", 2, 128, 2, 32, 1, 3),
    ("up_disp_2", 1, 1, 2, 1, 1, "-"),
    ("w_disp_ref_a", 1, 32, 1, 32, 1, "-"),
    ("corr_1d_res", 1, 32, 1, 21, 1, "-"),
    ("disp_res_conv1_1", 1, 54, 1, 64, 1, 1),
    ("disp_res_conv1_2", 1, 64, 1, 64, 1, 3),
    ("disp_res_conv1_3", 1, 64, 1, 32, 1, 3),
    ("disp_res_1", 1, 32, 1, 1, 1, 3),
    ("disp_1", 1, 1, 1, 1, 1, "-"),
]
TABLE1 = {"stem": STEM, "edge": EDGE, "matching": MATCHING, "encoder": ENCODER,
          "decoder": DECODER, "rp1": RP1}
NO_BN_RELU = {"edge_score", "disp_2", "disp_res_1"} | {f"{tap}_edge_score" for tap in SIDE_TAPS}
STRIDE2 = {"conv1_1", "conv3_1", "res3_1", "conv_edge_trans", "max_pool1", "pool_corr"}
DILATION = {**{f"conv4_{i}": 2 for i in range(1, 7)}, **{f"res4_{i}": 2 for i in range(1, 7)},
            **{f"res5_{i}": 4 for i in range(1, 4)}}


def _channels(x):
    return x.shape[1]


@pytest.fixture(scope="module")
def table1_record():
    """Runs the full-width RP_2 model once with a hook on every layer of the containers."""
    torch.manual_seed(0)
    model = EdgeStereo(pyramid="RP_2", ops="reference")
    record, handles = {}, []

    def hook(name):
        def fn(module, args, output):
            tensors = [a for a in args if isinstance(a, torch.Tensor)]
            cin = sum(map(_channels, tensors)) if isinstance(module, Concat) else _channels(
                tensors[0])
            record.setdefault(name, []).append(
                (output.shape[0], cin, tuple(tensors[0].shape[-2:]), _channels(output),
                 tuple(output.shape[-2:])))
        return fn

    for cname, container in model.named_children():
        for lname, layer in container.named_children():
            handles.append(layer.register_forward_hook(hook(f"{cname}.{lname}")))
    left, right = torch.randn(1, 3, H, W), torch.randn(1, 3, H, W)
    with torch.no_grad():
        model(left, right)
    for h in handles:
        h.remove()
    return model, record


def test_table1_layer_names_are_exactly_the_table(table1_record):
    model, record = table1_record
    layers = {f"{c}.{n}" for c, container in model.named_children()
              for n, _ in container.named_children()}
    table = {f"{c}.{row[0]}" for c, rows in TABLE1.items() for row in rows}
    assert layers == table, (sorted(layers - table), sorted(table - layers))
    assert set(record) == table  # and every one of them runs


@pytest.mark.parametrize("container,row", [(c, r) for c, rows in TABLE1.items() for r in rows],
                         ids=lambda v: v if isinstance(v, str) else v[0])
def test_table1_row(table1_record, container, row):
    model, record = table1_record
    name, streams, cin, sin, cout, sout, kernel = row
    calls = record[f"{container}.{name}"]
    assert len(calls) == 1, f"{name} ran {len(calls)} times"
    batch, got_cin, in_hw, got_cout, out_hw = calls[0]
    assert batch == streams, f"{name}: batch {batch}, expected {streams} stream(s)"
    assert (got_cin, got_cout) == (cin, cout), f"{name}: channels {got_cin}/{got_cout}"
    assert in_hw == (H // sin, W // sin), f"{name}: input resolution {in_hw}"
    assert out_hw == (H // sout, W // sout), f"{name}: output resolution {out_hw}"

    layer = getattr(getattr(model, container), name)
    if isinstance(layer, (ConvBlock, DeconvBlock)):
        conv = layer[0]
        assert conv.kernel_size == (kernel, kernel)
        has_bn_relu = any(isinstance(m, nn.BatchNorm2d) for m in layer) and isinstance(
            layer[-1], nn.ReLU)
        assert has_bn_relu == (name not in NO_BN_RELU), f"{name}: BN/ReLU {has_bn_relu}"
        if isinstance(layer, DeconvBlock):
            assert isinstance(conv, nn.ConvTranspose2d) and conv.stride == (2, 2)
        else:
            assert conv.stride == ((2, 2) if name in STRIDE2 else (1, 1))
    else:
        assert kernel == "-", f"{name} should be a conv block"
    if name in DILATION:
        assert layer.conv2[0].dilation == (DILATION[name],) * 2
        assert layer.conv2[0].stride == (1, 1)


def test_bottleneck_widths_follow_resnet50():
    model = EdgeStereo.tiny(width=1.0, blocks=(1, 1, 1, 1), ops="reference")
    for name, mid in [("res2_1", 64), ("res3_1", 128), ("res4_1", 256), ("res5_1", 512)]:
        assert getattr(model.encoder, name).conv2[0].in_channels == mid
    for name, mid in [("conv2_1", 64), ("conv3_1", 128), ("conv4_1", 256)]:
        assert getattr(model.edge, name).conv2[0].in_channels == mid


# -- shapes, gradients -------------------------------------------------------------------


@pytest.mark.parametrize("use_edge", [True, False])
@pytest.mark.parametrize("pyramid,scales", [("RP_2", [2, 1]), ("RP_4", [4, 2, 1]),
                                            ("RP_8", [8, 4, 2, 1]), ("no_RP", [1]), ("cascade", [1, 1])])
def test_every_variant_forward_backward_odd_size(pyramid, scales, use_edge):
    torch.manual_seed(0)
    model = EdgeStereo.tiny(pyramid=pyramid, use_edge=use_edge, ops="reference")
    b, h, w = 2, 67, 131
    left, right = torch.randn(b, 3, h, w), torch.randn(b, 3, h, w)
    out = model(left, right)
    assert out["scales"] == scales
    assert [tuple(d.shape) for d in out["disparities"]] == [
        (b, 1, math.ceil(h / s), math.ceil(w / s)) for s in scales]
    assert out["disparity"] is out["disparities"][-1]
    assert out["disparity"].shape == (b, 1, h, w)
    loss = sum(d.abs().mean() for d in out["disparities"])
    if use_edge:
        half = (b, 1, math.ceil(h / 2), math.ceil(w / 2))
        assert out["edge"].shape == out["edge_logits"].shape == half
        assert len(out["edge_side_logits"]) == 4
        assert all(t.shape == half for t in out["edge_side_logits"])
        assert torch.allclose(out["edge"], torch.sigmoid(out["edge_logits"]))
        loss = loss + out["edge_logits"].mean() + sum(t.mean() for t in out["edge_side_logits"])
    else:
        assert out["edge"] is None and out["edge_logits"] is None
        assert out["edge_side_logits"] is None
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    assert not missing, missing
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())


def test_without_edge_the_hybrid_feature_has_225_channels():
    model = EdgeStereo.tiny(use_edge=False, width=1.0, ops="reference")
    assert model.edge is None and not hasattr(model.matching, "conv_edge_trans")
    assert model.matching.out_channels == 225
    assert model.encoder.res2_1.conv1[0].in_channels == 225


def test_no_rp_decoder_is_three_deconvolutions_and_one_convolution():
    """Table 3's no_RP: "3 deconvolutional blocks and 1 convolutional layer" to full size."""
    model = EdgeStereo(pyramid="no_RP", ops="reference")
    dec = model.decoder
    assert dec.names == ["disp_deconv1", "disp_deconv2", "disp_deconv3", "disp_1"]
    chans = [(getattr(dec, n)[0].in_channels, getattr(dec, n)[0].out_channels) for n in dec.names]
    assert chans == [(512, 256), (256, 128), (128, 32), (32, 1)]
    assert all(isinstance(getattr(dec, n), DeconvBlock) for n in dec.names[:3])
    assert len(dec.disp_1) == 1  # no BN/ReLU on the regression layer
    assert model.residual_scales == [] and model.cascade is None
    assert not any(name.startswith("rp") for name, _ in model.named_children())


def test_cascade_refines_the_no_rp_disparity():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(pyramid="cascade", max_disp=8, ops="reference").eval()
    base = EdgeStereo.tiny(pyramid="no_RP", max_disp=8, ops="reference").eval()
    missing, unexpected = base.load_state_dict(model.state_dict(), strict=False)
    assert not missing and all(k.startswith("cascade.") for k in unexpected)
    left, right = torch.randn(1, 3, 24, 40), torch.randn(1, 3, 24, 40)
    with torch.no_grad():
        out, ref = model(left, right), base(left, right)
        torch.testing.assert_close(out["disparities"][0], ref["disparity"], rtol=0, atol=0)
        assert model.output_names == ["s1", "cascade"] and out["scales"] == [1, 1]
        # A zero residual head: the cascaded network returns its input.
        model.cascade.casc_res[0].weight.zero_()
        model.cascade.casc_res[0].bias.zero_()
        torch.testing.assert_close(model(left, right)["disparity"], ref["disparity"], rtol=0, atol=0)


def test_edge_branch_without_embedding():
    """Table 2's "baseline + edge-aware smoothness": the edge branch exists (its edge map
    drives the smoothness loss) but the hybrid feature has no edge channels."""
    torch.manual_seed(0)
    model = EdgeStereo.tiny(width=1.0, embed_edge=False, ops="reference")
    assert model.edge is not None and not hasattr(model.matching, "conv_edge_trans")
    assert model.matching.out_channels == 225 and model.config["embed_edge"] is False
    left, right = torch.randn(1, 3, 24, 40), torch.randn(1, 3, 24, 40)
    out = model(left, right)
    assert out["edge"] is not None
    out["disparity"].abs().mean().backward()
    assert all(p.grad is None for p in model.edge_parameters())  # no path but the smoothness loss


def test_torchvision_stem_variant():
    model = EdgeStereo(stem="resnet", blocks=(1, 1, 1, 1), ops="reference")
    assert model.stem.names == ["conv1"] and model.stem.conv1[0].kernel_size == (7, 7)
    assert model.stem.conv1[0].stride == (2, 2) and model.stem.out_channels == 64
    assert model.edge.conv2_1.conv1[0].in_channels == 64 and model.edge.taps[0] == "conv1"
    assert hasattr(model.edge, "conv1_edge_1") and model.matching.conv_trans[0].in_channels == 64
    assert model.rp1.disp_ref[0].in_channels == 64
    out = model(torch.randn(1, 3, 24, 40), torch.randn(1, 3, 24, 40))
    assert out["disparity"].shape == (1, 1, 24, 40)


def test_imagenet_input_normalisation():
    torch.manual_seed(0)
    norm = EdgeStereo.tiny(input_norm="imagenet", ops="reference").eval()
    plain = EdgeStereo.tiny(ops="reference").eval()
    plain.load_state_dict(norm.state_dict())  # the statistics are not weights
    left, right = torch.rand(1, 3, 24, 40), torch.rand(1, 3, 24, 40)
    mean, std = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1), torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    with torch.no_grad():
        a, b = norm(left, right), plain((left - mean) / std, (right - mean) / std)
    torch.testing.assert_close(a["disparity"], b["disparity"])
    torch.testing.assert_close(a["edge"], b["edge"])


def test_checkpoints_with_the_old_side_branch_names_load():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference")
    state = model.state_dict()
    old = {}
    renames = {v: k for k, v in model.edge.legacy_names().items()}
    for key, value in state.items():
        parts = key.split(".")
        if parts[0] == "edge" and parts[1] in renames:
            parts[1] = renames[parts[1]]
        old[".".join(parts)] = value
    assert "edge.edge_side1_conv1.0.weight" in old and "edge.edge_side4_score.0.bias" in old
    # The tiny preset's taps are the last blocks of one-block stages: conv2_1, conv3_1, conv4_1.
    assert model.edge.taps == ["conv1_3", "conv2_1", "conv3_1", "conv4_1"]
    fresh = EdgeStereo.tiny(ops="reference")
    fresh.load_state_dict(old)  # strict: every key found under its new name
    for key, value in state.items():
        assert torch.equal(fresh.state_dict()[key], value), key


def test_gradients_reach_the_edge_branch_through_the_embedding():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference")
    left, right = torch.randn(2, 3, 40, 72), torch.randn(2, 3, 40, 72)
    model(left, right)["disparity"].abs().mean().backward()  # a disparity-only loss
    edge = model.edge
    for layer in [edge.conv_edge, edge.conv4_1, edge.conv2_1, edge.conv1_3_edge_1]:
        grads = [p.grad for p in layer.parameters()]
        assert all(g is not None and g.abs().sum() > 0 for g in grads)
    # The edge score is not on that path: it is the embedding (conv_edge_trans) that links.
    assert all(p.grad is None for p in edge.edge_score.parameters())
    assert model.matching.conv_edge_trans[0].weight.grad.abs().sum() > 0


def test_only_the_embedding_links_edge_branch_and_disparity():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference")
    with torch.no_grad():
        model.matching.conv_edge_trans[0].weight.zero_()
    left, right = torch.randn(2, 3, 40, 72), torch.randn(2, 3, 40, 72)
    model(left, right)["disparity"].abs().mean().backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in model.edge_parameters())


def test_padding_is_replicate_on_bottom_and_right():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(pyramid="RP_8", ops="reference").eval()
    left, right = torch.randn(1, 3, 67, 131), torch.randn(1, 3, 67, 131)
    padded = [nn.functional.pad(x, (0, 5, 0, 5), mode="replicate") for x in (left, right)]
    with torch.no_grad():
        out, ref = model(left, right), model(*padded)
    for s, d, r in zip(out["scales"], out["disparities"], ref["disparities"]):
        torch.testing.assert_close(d, r[..., : d.shape[-2], : d.shape[-1]], rtol=0, atol=0)
    torch.testing.assert_close(out["edge"], ref["edge"][..., :34, :66], rtol=0, atol=0)


def test_eval_mode_and_forward_edge():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference").eval()
    left, right = torch.randn(1, 3, 37, 50), torch.randn(1, 3, 37, 50)
    with torch.no_grad():
        out = model(left, right)
        edge_only = model.forward_edge(left)
    assert out["disparity"].shape == (1, 1, 37, 50) and out["edge"].shape == (1, 1, 19, 25)
    # Not bitwise: forward() runs the stem on both views as one batch of 2.
    torch.testing.assert_close(edge_only["edge"], out["edge"])
    torch.testing.assert_close(edge_only["edge_logits"], out["edge_logits"])
    assert set(edge_only) == {"edge", "edge_logits", "edge_side_logits"}
    with pytest.raises(RuntimeError, match="use_edge=False"):
        EdgeStereo.tiny(use_edge=False, ops="reference").forward_edge(left)


def test_left_right_consistency_of_disparity_sign():
    """Left pixel x seen at x - 8 in the right image: the correlation channel of
    displacement 4 (at 1/2) peaks, averaged over the image (Cauchy-Schwarz: identical
    features correlate best, whatever the weights)."""
    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference").eval()
    img = torch.randn(1, 3, 32, 96)
    left, right = img[..., :-8], img[..., 8:]  # left(x) = right(x - 8): disparity 8, 4 at 1/2
    feats = {}
    model.matching.corr_1d.register_forward_hook(lambda m, a, o: feats.setdefault("c", o))
    with torch.no_grad():
        model(left, right)
    corr = feats["c"][..., 10:]  # away from the left border, where matches exist
    assert corr.mean(dim=(0, 2, 3)).argmax().item() == 4


# -- parameter groups, presets, CLI --------------------------------------------------------


def test_parameter_groups_partition_the_model():
    model = EdgeStereo.tiny(ops="reference")
    groups = [model.stem_parameters(), model.edge_parameters(), model.disparity_parameters()]
    ids = [{id(p) for p in g} for g in groups]
    assert all(ids) and not (ids[0] & ids[1] or ids[0] & ids[2] or ids[1] & ids[2])
    assert set().union(*ids) == {id(p) for p in model.parameters()}
    emb = {id(p) for p in model.matching.conv_edge_trans.parameters()}
    assert emb <= ids[2]  # the edge feature embedding trains with the disparity branch


def test_tiny_preset_and_width_scaling():
    model = EdgeStereo.tiny(ops="reference")
    assert model.config == full_config(tiny_config())
    assert {k: model.config[k] for k in tiny_config()} == {**tiny_config(), "blocks": (1, 1, 1, 1)}
    assert EdgeStereo.tiny(pyramid="RP_2", ops="reference").config["pyramid"] == "RP_2"
    assert sum(p.numel() for p in model.parameters()) < 1_000_000
    with pytest.raises(TypeError, match="unknown"):
        tiny_config(depth=3)
    # An extreme width: every channel count clamps to 1, the correlation keeps its 97.
    small = EdgeStereo(width=1e-3, blocks=(1, 1, 1, 1), ops="reference")
    convs = [m for m in small.modules() if isinstance(m, nn.Conv2d)]
    assert min(c.out_channels for c in convs) == 1
    assert small.matching.out_channels == 1 + 97 + 1
    out = small(torch.randn(2, 3, 16, 24), torch.randn(2, 3, 16, 24))
    assert out["disparity"].shape == (2, 1, 16, 24)


def test_full_model_parameter_count_cli(capsys):
    with torch.device("meta"):
        model = EdgeStereo(ops="reference")
    total = sum(p.numel() for p in model.parameters())
    assert parameter_report()["total"] == total
    assert model_cli(["--params"]) == 0
    printed = capsys.readouterr().out
    assert f"{total:,} parameters" in printed and "RP_4" in printed


def test_import_is_light():
    subprocess.run([sys.executable, "-c", "import sys, edgestereo; assert 'torch' not in sys.modules"],
                   check=True)


def test_set_ops_switches_every_op():
    from edgestereo_ops import OpModule

    model = EdgeStereo.tiny(ops="native").set_ops("reference")
    assert model.ops == "reference"
    ops = [m for m in model.modules() if isinstance(m, OpModule)]
    # RP_4: the matching correlation, and a warp and a correlation at each of 2 residual levels.
    assert sorted(type(m).__name__ for m in ops) == ["Correlation1d"] * 3 + ["DisparityWarp"] * 2
    assert {m.ops for m in ops} == {"reference"}
    with pytest.raises(ValueError, match=r"ops: expected one of \('native', 'reference'\), got 'cuda'"):
        model.set_ops("cuda")


# -- bad input -----------------------------------------------------------------------------


@pytest.mark.parametrize("left,right,exc,match", [
    (torch.rand(3, 16, 16), torch.rand(3, 16, 16), ValueError, r"left: expected .*\[B, 3, H, W\]"),
    (torch.rand(1, 1, 16, 16), torch.rand(1, 1, 16, 16), ValueError, "left: expected"),
    (torch.rand(1, 3, 16, 16), torch.rand(1, 3, 16, 18), ValueError, "right: expected the shape"),
    (torch.rand(1, 3, 16, 16), torch.rand(2, 3, 16, 16), ValueError, "right: expected the shape"),
    (torch.rand(1, 3, 16, 16), torch.rand(1, 3, 16), ValueError, "right: expected"),
    (torch.zeros(1, 3, 16, 16, dtype=torch.uint8), torch.rand(1, 3, 16, 16), TypeError,
     "left: expected a floating"),
    (torch.rand(1, 3, 16, 16), torch.rand(1, 3, 16, 16).double(), TypeError, "right: expected"),
    (torch.rand(1, 3, 0, 16), torch.rand(1, 3, 0, 16), ValueError, "left: expected B, H, W >= 1"),
    ([1, 2], torch.rand(1, 3, 16, 16), TypeError, "left: expected a torch.Tensor"),
])
def test_bad_images(left, right, exc, match):
    model = EdgeStereo.tiny(ops="reference")
    with pytest.raises(exc, match=match):
        model(left, right)


@pytest.mark.parametrize("kwargs,exc,match", [
    (dict(pyramid="RP_16"), ValueError, "pyramid: expected one of"),
    (dict(max_disp=-1), ValueError, "max_disp: expected"),
    (dict(max_disp=9.5), ValueError, "max_disp: expected"),
    (dict(width=0), ValueError, "width: expected"),
    (dict(blocks=(1, 1, 1)), ValueError, "blocks: expected 4"),
    (dict(blocks=(1, 0, 1, 1)), ValueError, "blocks: expected"),
    (dict(use_edge="yes"), TypeError, "use_edge: expected a bool"),
    (dict(use_edge=False, embed_edge=True), ValueError, "embed_edge: the edge feature embedding needs"),
    (dict(stem="vgg"), ValueError, "stem: expected one of"),
    (dict(input_norm="bgr"), ValueError, "input_norm: expected one of"),
    (dict(ops="cuda"), ValueError, "ops: expected one of"),
])
def test_bad_config(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        EdgeStereo.tiny(**kwargs)


# -- the resize grid ------------------------------------------------------------------------


def test_upsample_follows_the_strided_conv_grid():
    x = torch.arange(5.0).view(1, 1, 1, 5).expand(1, 1, 3, 5)
    y = upsample(x, 4)
    assert y.shape == (1, 1, 12, 20)
    expected = torch.cat([torch.arange(17.0) / 4, torch.full((3,), 4.0)])
    torch.testing.assert_close(y[0, 0, 1], expected)
    # A stride-2 conv (kernel 3, pad 1) samples input pixel 2 i: subsampling the upsampled
    # image by the factor gives the original back exactly.
    torch.testing.assert_close(upsample(x, 2)[..., ::2, ::2], x)
    assert isinstance(Add()(x, x), torch.Tensor)


def test_every_op_call_is_a_named_profiler_range():
    """The benchmark attributes time to our ops through these ranges (both backends)."""
    from torch.profiler import profile

    model = EdgeStereo.tiny(pyramid="RP_8", ops="reference")
    left, right = torch.randn(1, 3, 32, 48), torch.randn(1, 3, 32, 48)
    with profile() as prof:
        model(left, right)
    names = [e.name for e in prof.events() if e.name.startswith("edgestereo_ops.")]
    # One matching correlation, then a warp and a correlation per residual level (3).
    assert names.count("edgestereo_ops.correlation1d") == 4
    assert names.count("edgestereo_ops.disparity_warp") == 3
