"""ImageNet ResNet-50 weights into the stem and edge backbone (model.pretrained_stem): both file
layouts, the mapping checked by running the copied layers against a hand-written ResNet, the
errors, and a training run that keeps the ImageNet stem frozen in all three stages.

The "ImageNet" files are state dicts these tests write with torchvision's and PSPNet's key names
and shapes (random values): torchvision is not a dependency, and no download happens here.
"""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from edgestereo.model import EdgeStereo
from edgestereo.model.layers import scaled
from edgestereo.model.imagenet import PretrainedError, detect_layout, load_resnet50


pytestmark = pytest.mark.usefixtures("one_thread")


def _bn(state, name, c, g):
    state[f"{name}.weight"] = torch.rand(c, generator=g) + 0.5
    state[f"{name}.bias"] = torch.randn(c, generator=g) * 0.1
    state[f"{name}.running_mean"] = torch.randn(c, generator=g) * 0.1
    state[f"{name}.running_var"] = torch.rand(c, generator=g) + 0.5
    state[f"{name}.num_batches_tracked"] = torch.tensor(1000)


def resnet_state(deep: bool, width: float = 1.0, blocks=(3, 4, 6, 3), seed: int = 0) -> dict:
    """A ResNet-50 state dict with torchvision's key names (PSPNet's deep stem when ``deep``)."""
    g = torch.Generator().manual_seed(seed)
    s = lambda c: scaled(c, width)  # noqa: E731
    conv = lambda cout, cin, k: torch.randn(cout, cin, k, k, generator=g) * (2.0 / (cin * k * k)) ** 0.5  # noqa: E731
    state = {}
    if deep:
        for i, (cin, cout) in enumerate([(3, 64), (64, 64), (64, 128)], start=1):
            state[f"conv{i}.weight"] = conv(s(cout), s(cin) if i > 1 else 3, 3)
            _bn(state, f"bn{i}", s(cout), g)
        cin = s(128)
    else:
        state["conv1.weight"] = conv(s(64), 3, 7)
        _bn(state, "bn1", s(64), g)
        cin = s(64)
    for layer, (n, planes) in enumerate(zip(blocks, (64, 128, 256, 512)), start=1):
        for i in range(n):
            p = f"layer{layer}.{i}"
            mid, out = s(planes), s(4 * planes)
            state[f"{p}.conv1.weight"] = conv(mid, cin, 1)
            state[f"{p}.conv2.weight"] = conv(mid, mid, 3)
            state[f"{p}.conv3.weight"] = conv(out, mid, 1)
            for k, c in ((1, mid), (2, mid), (3, out)):
                _bn(state, f"{p}.bn{k}", c, g)
            if i == 0:
                state[f"{p}.downsample.0.weight"] = conv(out, cin, 1)
                _bn(state, f"{p}.downsample.1", out, g)
            cin = out
    state["fc.weight"] = torch.randn(1000, cin, generator=g) * 0.01
    state["fc.bias"] = torch.zeros(1000)
    return state


def _bn_eval(x, state, name):
    return F.batch_norm(x, state[f"{name}.running_mean"], state[f"{name}.running_var"],
                        state[f"{name}.weight"], state[f"{name}.bias"], training=False, eps=1e-5)


def _bottleneck(x, state, p, stride=1, dilation=1):
    """torchvision's Bottleneck (stride on the 3x3), written out."""
    y = F.relu(_bn_eval(F.conv2d(x, state[f"{p}.conv1.weight"]), state, f"{p}.bn1"))
    y = F.relu(_bn_eval(F.conv2d(y, state[f"{p}.conv2.weight"], stride=stride, padding=dilation,
                                 dilation=dilation), state, f"{p}.bn2"))
    y = _bn_eval(F.conv2d(y, state[f"{p}.conv3.weight"]), state, f"{p}.bn3")
    if f"{p}.downsample.0.weight" in state:
        x = _bn_eval(F.conv2d(x, state[f"{p}.downsample.0.weight"], stride=stride), state, f"{p}.downsample.1")
    return F.relu(y + x)


def _resnet_features(state, x, deep: bool):
    """The stem output and layer1..layer3 of the file's ResNet (layer3 dilated, as PSPNet's)."""
    if deep:
        for i, stride in ((1, 2), (2, 1), (3, 1)):
            x = F.relu(_bn_eval(F.conv2d(x, state[f"conv{i}.weight"], stride=stride, padding=1), state, f"bn{i}"))
    else:
        x = F.relu(_bn_eval(F.conv2d(x, state["conv1.weight"], stride=2, padding=3), state, "bn1"))
    stem = x
    x = F.max_pool2d(x, 3, 2, 1)
    outs = []
    for layer, stride, dilation in ((1, 1, 1), (2, 2, 1), (3, 1, 2)):
        i = 0
        while f"layer{layer}.{i}.conv1.weight" in state:
            x = _bottleneck(x, state, f"layer{layer}.{i}", stride if i == 0 else 1, dilation)
            i += 1
        outs.append(x)
    return stem, outs


@pytest.mark.parametrize("deep", [True, False], ids=["deep_stem", "torchvision"])
def test_the_copied_layers_compute_the_files_resnet(tmp_path, deep):
    state = resnet_state(deep, blocks=(2, 1, 1, 1))
    path = tmp_path / "resnet50.pth"
    torch.save(state, path)
    model = EdgeStereo(stem="deep" if deep else "resnet", blocks=(2, 1, 1, 1), ops="reference").eval()
    report = load_resnet50(model, path)
    assert report["layout"] == ("deep" if deep else "torchvision")
    assert {k.split(".")[0] for k in report["unused"]} == {"layer4", "fc"}
    assert len(report["loaded"]) == len(state) - sum(k.startswith(("layer4", "fc")) for k in state)
    prefix = "stem.conv1_1.0.weight" if deep else "stem.conv1.0.weight"
    assert torch.equal(model.state_dict()[prefix], state["conv1.weight"])
    x = torch.rand(1, 3, 32, 48)
    stem, outs = _resnet_features(state, x, deep)
    with torch.no_grad():
        ours = model.stem(x)
        torch.testing.assert_close(ours, stem)
        y = model.edge.max_pool1(ours)
        for names, expected in zip(model.edge.stage_names, outs):
            for name in names:
                y = getattr(model.edge, name)(y)
            torch.testing.assert_close(y, expected, rtol=1e-4, atol=1e-5)
    # The encoder (res2..res5) is not ResNet-50's: nothing of the file went there.
    assert not any(k.startswith(("encoder.", "matching.", "decoder.", "rp")) for k in report["loaded"])


def test_wrapped_and_data_parallel_files_load():
    state = resnet_state(True, blocks=(1, 1, 1, 1))
    wrapped = {"state_dict": {f"module.{k}": v for k, v in state.items()}, "epoch": 100}
    model = EdgeStereo(blocks=(1, 1, 1, 1), ops="reference")
    assert load_resnet50(model, wrapped)["layout"] == "deep"
    assert torch.equal(model.edge.conv4_1.shortcut[0].weight, state["layer3.0.downsample.0.weight"])
    assert detect_layout(resnet_state(False, width=0.125, blocks=(1, 1, 1, 1))) == "torchvision"


def test_errors_name_the_keys(tmp_path):
    deep_model = EdgeStereo(blocks=(1, 1, 1, 1), ops="reference")
    with pytest.raises(PretrainedError, match=r"torchvision-stem ResNet-50 .*stem='deep'.*stem='resnet'"):
        load_resnet50(deep_model, resnet_state(False, blocks=(1, 1, 1, 1)))
    tiny = EdgeStereo.tiny(ops="reference")
    with pytest.raises(PretrainedError, match=r"conv1.weight has shape \[64, 3, 3, 3\] but the model's "
                                              r"stem.conv1_1.0.weight is \[8, 3, 3, 3\].*width=0.125"):
        load_resnet50(tiny, resnet_state(True, blocks=(1, 1, 1, 1)))
    partial = resnet_state(True, blocks=(1, 1, 1, 1))
    del partial["layer2.0.conv2.weight"]
    with pytest.raises(PretrainedError, match=r"missing 1 tensor\(s\).*layer2.0.conv2.weight"):
        load_resnet50(deep_model, partial)
    with pytest.raises(PretrainedError, match=r"missing .*layer1.1.conv1.weight"):  # the model has more blocks
        load_resnet50(EdgeStereo(blocks=(2, 1, 1, 1), ops="reference"), resnet_state(True, blocks=(1, 1, 1, 1)))
    with pytest.raises(PretrainedError, match="not a ResNet state dict"):
        load_resnet50(deep_model, {"weight": torch.zeros(1)})
    bad = tmp_path / "bad.pth"
    bad.write_bytes(b"not a zip")
    with pytest.raises(PretrainedError, match=r"bad.pth: not a readable PyTorch file"):
        load_resnet50(deep_model, bad)
    with pytest.raises(PretrainedError, match="no such file"):
        load_resnet50(deep_model, tmp_path / "missing.pth")
    before = {k: v.clone() for k, v in deep_model.state_dict().items()}
    with pytest.raises(PretrainedError):  # checked before anything is copied
        load_resnet50(deep_model, partial)
    assert all(torch.equal(before[k], v) for k, v in deep_model.state_dict().items())


def test_training_keeps_the_imagenet_stem_frozen_in_all_three_stages(tmp_path):
    from test_train import small_config

    from edgestereo.train import train

    path = tmp_path / "resnet_tiny.pth"
    state = resnet_state(True, width=0.125, blocks=(1, 1, 1, 1))  # the tiny preset's shapes
    torch.save(state, path)
    cfg = small_config(f"model.pretrained_stem={path}", "stage2.freeze_stem=auto", "stage3.freeze_stem=auto",
                       "stage1.iterations=2", "stage2.iterations=2", "stage3.iterations=2")
    result = train(cfg, tmp_path / "run", ops="reference", progress=False)
    model = result["model"]
    assert result["config"]["input_norm"] == "imagenet"  # what ImageNet weights expect
    stem = model.stem.state_dict()
    for src, dst in (("conv1", "conv1_1"), ("conv2", "conv1_2"), ("conv3", "conv1_3")):
        assert torch.equal(stem[f"{dst}.0.weight"], state[f"{src}.weight"])
        bn = src.replace("conv", "bn")
        assert torch.equal(stem[f"{dst}.1.running_mean"], state[f"{bn}.running_mean"])  # eval-mode BN
    # The edge backbone started from the file and was trained in stage 1.
    assert not torch.equal(model.edge.conv2_1.conv1[0].weight, state["layer1.0.conv1.weight"])
    log = (tmp_path / "run" / "train_log.csv").read_text()
    assert "lr" in log
    with pytest.raises(Exception, match="stage1.freeze_stem: true, but the stem is randomly initialised"):
        train(small_config("stage1.freeze_stem=true"), tmp_path / "run2", ops="reference", progress=False)
