"""The Python API: ``edgestereo.load_model`` and ``edgestereo.predict`` on every input type the
field uses (numpy uint8/float, PIL, torch; single or batch; any size), the edge map on the
model's grid, clear errors, and the README's example run as written."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import edgestereo
from edgestereo.checkpoint import CheckpointError
from edgestereo.data import SyntheticStereo

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def checkpoint(tiny_checkpoint):
    return tiny_checkpoint


@pytest.fixture(scope="module")
def pair():
    s = SyntheticStereo(1, height=37, width=75, seed=3)[0]  # odd size: padded and cropped back inside
    return [(s[v].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for v in ("left", "right")]


def test_exported_and_lazy():
    assert edgestereo.load_model is edgestereo.api.load_model and edgestereo.predict is edgestereo.api.predict
    code = "import sys, edgestereo; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"  # importing the package stays light


def test_every_input_type_gives_the_same_prediction(checkpoint, pair):
    model = edgestereo.load_model(checkpoint)
    assert not model.training
    left, right = pair
    ref = edgestereo.predict(model, left, right)
    assert ref["disparity"].shape == (37, 75) and ref["disparity"].dtype == np.float32
    assert ref["edge"].shape == (37, 75) and 0 <= ref["edge"].min() and ref["edge"].max() <= 1
    tensor = lambda a: torch.from_numpy(a).permute(2, 0, 1).contiguous()  # noqa: E731
    same = {
        "float numpy": edgestereo.predict(model, left / 255.0, right / 255.0),
        "PIL": edgestereo.predict(model, Image.fromarray(left), Image.fromarray(right)),
        "uint8 tensor": edgestereo.predict(model, tensor(left), tensor(right)),
        "float tensor": edgestereo.predict(model, tensor(left).float() / 255, tensor(right).float() / 255),
    }
    for name, out in same.items():
        d = out["disparity"]
        d = d.numpy() if isinstance(d, torch.Tensor) else d
        np.testing.assert_allclose(d, ref["disparity"], rtol=1e-5, atol=1e-5, err_msg=name)
    assert isinstance(same["float tensor"]["disparity"], torch.Tensor)
    batch = edgestereo.predict(model, np.stack([left, left[:, ::-1]]), np.stack([right, right[:, ::-1]]))
    assert batch["disparity"].shape == (2, 37, 75)
    np.testing.assert_allclose(batch["disparity"][0], ref["disparity"], rtol=1e-4, atol=1e-4)
    tbatch = edgestereo.predict(model, tensor(left)[None].expand(3, -1, -1, -1), tensor(right)[None].expand(3, -1, -1, -1))
    assert tbatch["disparity"].shape == (3, 37, 75)
    grey = edgestereo.predict(model, left[..., 0], right[..., 0])  # grey: replicated to RGB
    assert grey["disparity"].shape == (37, 75)
    tiny = edgestereo.predict(model, left[:5, :7], right[:5, :7])  # smaller than the network's 1/8 scale
    assert tiny["disparity"].shape == (5, 7) and np.isfinite(tiny["disparity"]).all()
    model.train()
    edgestereo.predict(model, left, right)
    assert model.training  # its mode is restored


def test_edge_map_on_the_models_grid(checkpoint, pair):
    """The 1/2-scale edge map upsampled as the network upsamples (losses.resize_to_scale), not with
    F.interpolate's half-pixel grid (which shifts it by a quarter pixel)."""
    from edgestereo.losses import resize_to_scale

    model = edgestereo.load_model(checkpoint)
    left, right = pair
    out = edgestereo.predict(model, left, right)
    lt = torch.from_numpy(left).permute(2, 0, 1)[None].float() / 255
    rt = torch.from_numpy(right).permute(2, 0, 1)[None].float() / 255
    with torch.no_grad():
        raw = model(lt, rt)["edge"]
    expected = resize_to_scale(raw, 2, 1, (37, 75))[0, 0].numpy()
    np.testing.assert_array_equal(out["edge"], expected)
    half_pixel = torch.nn.functional.interpolate(raw, size=(37, 75), mode="bilinear", align_corners=False)
    assert np.abs(half_pixel[0, 0].numpy() - expected).max() > 1e-3


def test_bad_input_is_a_clear_error(checkpoint, pair):
    model = edgestereo.load_model(checkpoint)
    left, right = pair
    with pytest.raises(ValueError, match=r"left: a float image must hold values in \[0, 1\]"):
        edgestereo.predict(model, left.astype(np.float32), right / 255.0)
    with pytest.raises(ValueError, match="right: expected the shape of left"):
        edgestereo.predict(model, left, right[:20])
    with pytest.raises(ValueError, match="left: expected 1, 3 or 4 channels"):
        edgestereo.predict(model, left.transpose(2, 0, 1).copy(), right)  # channels-first numpy
    with pytest.raises(TypeError, match="left: expected a numpy array, a torch tensor or a PIL image"):
        edgestereo.predict(model, left.tolist(), right)
    with pytest.raises(TypeError, match="uint8"):
        edgestereo.predict(model, left.astype(np.uint16), right)
    with pytest.raises(ValueError, match="NaN"):
        edgestereo.predict(model, np.full((8, 8, 3), np.nan), np.zeros((8, 8, 3)))
    with pytest.raises(ValueError, match="non-empty"):
        edgestereo.predict(model, left[:0], right[:0])
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        edgestereo.load_model("missing.pt")


def test_load_model_without_a_path():
    from edgestereo.pretrained import default_checkpoint

    model = edgestereo.load_model()  # the shipped weights
    assert model.config == edgestereo.api.load_checkpoint_model(default_checkpoint())[0].config
    assert not model.training


def readme_block(heading: str) -> str:
    """The first ```python block after ``heading`` in the README."""
    text = (REPO / "README.md").read_text()
    section = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_python_example_runs(pair, tmp_path, monkeypatch):
    Image.fromarray(pair[0]).save(tmp_path / "left.png")
    Image.fromarray(pair[1]).save(tmp_path / "right.png")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(readme_block("## Python API"), "README.md", "exec"), scope)
    assert scope["disparity"].shape == (37, 75)
