"""The networks: shapes, torchvision-layout weights loading, and pretrained-weight errors."""

from __future__ import annotations

import pytest
import torch

from clothcli.errors import ModelError
from clothcli.learn.models import ARCHS, DEPTH_HEAD, build_model, load_pretrained, load_pretrained_file
from clothcli.learn.options import ARCH_NAMES
from clothcli.schema import load_schema

# torchvision's VGG layouts, written out independently of clothcli's cfg: the conv layers' indices in
# `features` and their (out, in) channels, then the three classifier Linear layers (fc6, fc7, fc8).
_TV_CONVS = {
    "vgg16": [(0, 64, 3), (2, 64, 64), (5, 128, 64), (7, 128, 128), (10, 256, 128), (12, 256, 256),
              (14, 256, 256), (17, 512, 256), (19, 512, 512), (21, 512, 512), (24, 512, 512), (26, 512, 512),
              (28, 512, 512)],
    "vgg19": [(0, 64, 3), (2, 64, 64), (5, 128, 64), (7, 128, 128), (10, 256, 128), (12, 256, 256),
              (14, 256, 256), (16, 256, 256), (19, 512, 256), (21, 512, 512), (23, 512, 512), (25, 512, 512),
              (28, 512, 512), (30, 512, 512), (32, 512, 512), (34, 512, 512)],
}
_TV_FC = [(0, 4096, 512 * 7 * 7), (3, 4096, 4096), (6, 1000, 4096)]


def torchvision_state_dict(name: str) -> dict[str, torch.Tensor]:
    """What `torchvision.models.vgg19().state_dict()` holds: same keys, same shapes, seeded values."""
    g = torch.Generator().manual_seed(7)
    sd: dict[str, torch.Tensor] = {}
    for idx, out_ch, in_ch in _TV_CONVS[name]:
        sd[f"features.{idx}.weight"] = torch.randn(out_ch, in_ch, 3, 3, generator=g) * 0.01
        sd[f"features.{idx}.bias"] = torch.randn(out_ch, generator=g)
    for idx, out_f, in_f in _TV_FC:
        sd[f"classifier.{idx}.weight"] = torch.empty(out_f, in_f).normal_(0, 0.01, generator=g)
        sd[f"classifier.{idx}.bias"] = torch.randn(out_f, generator=g)
    return sd


def _heads() -> dict[str, int]:
    return {p.key: p.n_classes for p in load_schema().properties}


@pytest.mark.parametrize("network,arch,fc_loaded", [("tactile", "vgg19", ("0", "3")), ("video", "vgg16", ("0",)),
                                                    ("depth", "vgg16", ("0", "3"))])
def test_torchvision_weights_load_into_paper_models(network, arch, fc_loaded):
    sd = torchvision_state_dict(arch)
    model = build_model(network, arch, _heads())
    loaded = load_pretrained(model, sd)
    convs = [f"features.{i}.{p}" for i, _, _ in _TV_CONVS[arch] for p in ("weight", "bias")]
    fcs = [f"classifier.{i}.{p}" for i in fc_loaded for p in ("weight", "bias")]
    assert sorted(loaded) == sorted(convs + fcs)  # fc8 (1000 ImageNet classes) has no counterpart
    own = model.state_dict()
    for key in loaded:
        assert torch.equal(own[key], sd[key]), key
    model.eval()
    with torch.no_grad():
        x = torch.zeros(1, 9, 3, 32, 32) if network == "video" else torch.zeros(1, 1 if network == "depth" else 3,
                                                                                  32, 32)
        out = model(x)
    expected = {DEPTH_HEAD: 2} if network == "depth" else _heads()
    assert {k: v.shape[1] for k, v in out.items()} == expected


def test_compact_models_give_one_logit_vector_per_property():
    assert tuple(ARCHS) == ARCH_NAMES  # the CLI's torch-free list of choices matches the models
    spec = ARCHS["compact"]
    h, w = spec.input_hw
    heads = _heads()
    for network, x in (("tactile", torch.randn(4, 3, h, w)), ("video", torch.randn(2, 9, 3, h, w)),
                       ("depth", torch.randn(3, 1, h, h))):
        out = build_model(network, "compact", heads).eval()(x)
        assert all(v.shape[0] == x.shape[0] for v in out.values())
        assert set(out) == ({DEPTH_HEAD} if network == "depth" else set(heads))


def test_image_model_initialises_video_model_trunk():
    """The paper initialises the video network from the image network: shared names carry over."""
    image = build_model("tactile", "compact", _heads())
    video = build_model("video", "compact", _heads())
    loaded = load_pretrained(video, image.state_dict())
    assert "features.0.weight" in loaded and "classifier.0.weight" in loaded
    assert not any(k.startswith(("lstm", "heads")) for k in loaded)
    assert torch.equal(video.state_dict()["features.0.weight"], image.state_dict()["features.0.weight"])


def test_pretrained_errors_are_model_errors(tmp_path):
    model = build_model("tactile", "compact", _heads())
    with pytest.raises(ModelError, match="no parameter matches"):
        load_pretrained(model, torchvision_state_dict("vgg16"))  # VGG shapes do not fit the compact net
    with pytest.raises(ModelError, match="no such weights file"):
        load_pretrained_file(model, str(tmp_path / "missing.pth"))
    junk = tmp_path / "junk.pth"
    junk.write_text("not torch")
    with pytest.raises(ModelError, match="not a torch weights file"):
        load_pretrained_file(model, str(junk))
    with pytest.raises(ModelError, match="unknown architecture"):
        build_model("tactile", "resnet", _heads())
