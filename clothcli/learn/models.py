"""The paper's three networks (Fig. 4), built with torch alone, with torchvision's VGG parameter names.

- tactile (a): a VGG trunk on one GelSight image, one linear head per property (multi-label).
- video (b): the VGG trunk up to fc6 on each of 9 frames, an LSTM over the fc6 features (hidden 2048
  for VGG), one head per property on the last hidden state.
- depth (c): a VGG trunk on the 11 cm depth patch around the grip point, one binary head (grip success).

Parameter names follow torchvision's `VGG` (`features.N.weight`, `classifier.0/3.weight`), so a user's
ImageNet weights file loads with `load_pretrained` (nothing is downloaded; torchvision is not needed).
The paper's archs are `vgg19` (tactile) and `vgg16` (video, depth). `compact` is a small BN-CNN with the
same module layout, the default on CPU: it trains a simulated benchmark in minutes, where a VGG on two
CPU cores would take days.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from clothcli.errors import ModelError
from clothcli.learn.options import DEFAULT_ARCH, GRIP_HEAD, NETWORKS, PAPER_ARCH  # noqa: F401 - re-exported

DEPTH_HEAD = "grip_success"
TRUNK_PREFIXES = ("features.", "classifier.")


@dataclass(frozen=True)
class ArchSpec:
    name: str
    conv_channels: tuple  # channels per conv layer, "M" = 2x2 max-pool (torchvision's cfg notation)
    pooled_hw: tuple[int, int]  # adaptive average pool output before the classifier
    fc_width: int  # width of fc6 / fc7
    lstm_hidden: int  # hidden state of the video network's LSTM
    input_hw: tuple[int, int]  # (height, width) the input is resized to
    batch_norm: bool
    stem_stride: int = 1  # stride of the first conv (2: it reads the input's full resolution at a quarter of the cost)


_VGG16 = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")
_VGG19 = (64, 64, "M", 128, 128, "M", 256, 256, 256, 256, "M", 512, 512, 512, 512, "M", 512, 512, 512, 512, "M")

ARCHS: dict[str, ArchSpec] = {
    "compact": ArchSpec("compact", (16, "M", 32, "M", 64, "M", 96, "M"), (2, 2), 256, 256, (64, 80), True),
    "compact2": ArchSpec("compact2", (16, "M", 32, "M", 64, "M", 96, "M"), (2, 2), 256, 256, (120, 160), True, 2),
    "vgg16": ArchSpec("vgg16", _VGG16, (7, 7), 4096, 2048, (224, 224), False),
    "vgg19": ArchSpec("vgg19", _VGG19, (7, 7), 4096, 2048, (224, 224), False),
}


def arch_spec(name: str) -> ArchSpec:
    if name not in ARCHS:
        raise ModelError(f"unknown architecture {name!r}; choose one of {', '.join(ARCHS)}")
    return ARCHS[name]


class MaxPool2x2(nn.MaxPool2d):
    """torchvision's 2x2 max-pool (stride 2, floor mode). Without gradients on CPU it takes the maximum of
    the four strided quarters: exactly the same values (max is exact, NaN propagates), 3-8x faster than
    torch's NCHW CPU kernel, which was most of the compact network's inference time. With gradients
    (training) it is torch's own pool, so training and its tie-breaking are untouched."""

    def __init__(self) -> None:
        super().__init__(kernel_size=2, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2] // 2 * 2, x.shape[-1] // 2 * 2
        if torch.is_grad_enabled() or x.device.type != "cpu" or x.dim() != 4 or not h or not w:
            return super().forward(x)
        return torch.maximum(torch.maximum(x[..., 0:h:2, 0:w:2], x[..., 0:h:2, 1:w:2]),
                             torch.maximum(x[..., 1:h:2, 0:w:2], x[..., 1:h:2, 1:w:2]))


def _features(spec: ArchSpec) -> nn.Sequential:
    """torchvision's `make_layers`: the same module indices, hence the same state-dict keys."""
    layers: list[nn.Module] = []
    in_ch = 3
    for item in spec.conv_channels:
        if item == "M":
            layers.append(MaxPool2x2())
            continue
        stride = spec.stem_stride if in_ch == 3 and not layers else 1
        layers.append(nn.Conv2d(in_ch, int(item), kernel_size=3, padding=1, stride=stride))
        if spec.batch_norm:
            layers.append(nn.BatchNorm2d(int(item)))
        layers.append(nn.ReLU(inplace=True))
        in_ch = int(item)
    return nn.Sequential(*layers)


def _last_channels(spec: ArchSpec) -> int:
    return int([c for c in spec.conv_channels if c != "M"][-1])


def _trunk_in(spec: ArchSpec) -> int:
    return _last_channels(spec) * spec.pooled_hw[0] * spec.pooled_hw[1]


class _VGGTrunk(nn.Module):
    """features → avgpool → classifier (fc6, fc7 as torchvision's classifier.0 and .3; no 1000-way fc8)."""

    def __init__(self, spec: ArchSpec, fc_layers: int, dropout: float):
        super().__init__()
        self.features = _features(spec)
        self.avgpool = nn.AdaptiveAvgPool2d(spec.pooled_hw)
        layers: list[nn.Module] = []
        width_in = _trunk_in(spec)
        for _ in range(fc_layers):
            layers += [nn.Linear(width_in, spec.fc_width), nn.ReLU(inplace=True), nn.Dropout(p=dropout)]
            width_in = spec.fc_width
        self.classifier = nn.Sequential(*layers)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        return self.classifier(torch.flatten(self.avgpool(self.features(x)), 1))


class TactileNet(_VGGTrunk):
    """Fig. 4(a): one image (B, 3, H, W) → {property: logits}."""

    def __init__(self, spec: ArchSpec, heads: dict[str, int], dropout: float = 0.5):
        super().__init__(spec, fc_layers=2, dropout=dropout)
        self.heads = nn.ModuleDict({k: nn.Linear(spec.fc_width, n) for k, n in heads.items()})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        z = self.embed(x)
        return {k: head(z) for k, head in self.heads.items()}


class VideoNet(_VGGTrunk):
    """Fig. 4(b): frames (B, T, 3, H, W) → fc6 per frame → LSTM → {property: logits} from the last state."""

    def __init__(self, spec: ArchSpec, heads: dict[str, int], dropout: float = 0.5):
        super().__init__(spec, fc_layers=1, dropout=dropout)
        self.lstm = nn.LSTM(spec.fc_width, spec.lstm_hidden, batch_first=True)
        self.dropout = nn.Dropout(p=dropout)
        self.heads = nn.ModuleDict({k: nn.Linear(spec.lstm_hidden, n) for k, n in heads.items()})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        b, t = x.shape[:2]
        feats = self.embed(x.flatten(0, 1)).view(b, t, -1)
        out, _ = self.lstm(feats)
        z = self.dropout(out[:, -1])
        return {k: head(z) for k, head in self.heads.items()}


class DepthNet(TactileNet):
    """Fig. 4(c): a depth patch (B, 1, H, W) → {grip_success: logits}.

    The patch is repeated to three channels so that the first conv keeps ImageNet's (64, 3, 3, 3) shape
    and a torchvision weights file loads unchanged.
    """

    def __init__(self, spec: ArchSpec, dropout: float = 0.5):
        super().__init__(spec, {DEPTH_HEAD: 2}, dropout)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return super().forward(x.expand(-1, 3, -1, -1))


def build_model(network: str, arch: str, heads: dict[str, int], dropout: float = 0.5) -> nn.Module:
    """`heads` maps property key → class count (ignored for depth, whose one head is binary)."""
    spec = arch_spec(arch)
    if network == "tactile":
        return TactileNet(spec, heads, dropout)
    if network == "video":
        return VideoNet(spec, heads, dropout)
    if network == "depth":
        return DepthNet(spec, dropout)
    raise ModelError(f"unknown network {network!r}; choose one of {', '.join(NETWORKS)}")


def load_pretrained(model: nn.Module, state: dict[str, torch.Tensor]) -> list[str]:
    """Copy every trunk tensor (`features.*`, `classifier.*`) whose name and shape match: an ImageNet
    VGG's convs, fc6 and fc7, or another clothcli model's trunk, as the paper initialises the video net
    from the image net. Returns the keys copied. Heads and the LSTM always start fresh; torchvision's
    fc8 (`classifier.6`, 1000 ImageNet classes) has no counterpart and is skipped.
    """
    if isinstance(state, dict) and "model_state" in state:
        state = state["model_state"]
    if not isinstance(state, dict):
        raise ModelError("pretrained weights: expected a state dict (name → tensor)")
    own = model.state_dict()
    matched = {k: v for k, v in state.items()
               if k.startswith(TRUNK_PREFIXES) and k in own and isinstance(v, torch.Tensor)
               and tuple(v.shape) == tuple(own[k].shape)}
    if not matched:
        sample = ", ".join(list(state)[:3])
        raise ModelError(f"pretrained weights: no parameter matches this model by name and shape (file has {sample}…)")
    with torch.no_grad():
        for key, value in matched.items():
            own[key].copy_(value.to(own[key].dtype))
    return sorted(matched)


def load_pretrained_file(model: nn.Module, path: str) -> list[str]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelError(f"{path}: no such weights file") from None
    except Exception as exc:  # noqa: BLE001 - pickle/zip errors of a file that is not a state dict
        raise ModelError(f"{path}: not a torch weights file ({type(exc).__name__})") from None
    return load_pretrained(model, state)
