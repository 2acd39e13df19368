"""The mini-Xception network (Arriaga et al. 2017), as trained on FER2013, and BatchNorm folding."""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from app.pipeline.types import EMOTIONS

# ---- the mini-Xception network (Arriaga et al. 2017), as trained on FER2013 ----------------------


class _MaxPoolSame(nn.Module):
    """3x3/2 max pooling with TensorFlow's 'same' padding (extra padding goes bottom/right)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        pad_h = max((-(-h // 2) - 1) * 2 + 3 - h, 0)
        pad_w = max((-(-w // 2) - 1) * 2 + 3 - w, 0)
        x = F.pad(x, (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2), value=float("-inf"))
        out: torch.Tensor = F.max_pool2d(x, 3, 2)
        return out


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, eps=1e-3, momentum=0.01)


class _SeparableConv(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(cin, cin, 3, padding=1, groups=cin, bias=False)
        self.pointwise = nn.Conv2d(cin, cout, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.pointwise(self.depthwise(x))
        return out


class _ResidualBlock(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.shortcut = nn.Conv2d(cin, cout, 1, stride=2, bias=False)
        self.shortcut_bn: nn.Module = _bn(cout)  # nn.Identity once folded (as bn1, bn2)
        self.sep1, self.sep2 = _SeparableConv(cin, cout), _SeparableConv(cout, cout)
        self.bn1: nn.Module = _bn(cout)
        self.bn2: nn.Module = _bn(cout)
        self.pool = _MaxPoolSame()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        residual = self.shortcut_bn(self.shortcut(x))
        y = F.relu(self.bn1(self.sep1(x)))
        y = self.pool(self.bn2(self.sep2(y)))
        out: torch.Tensor = y + residual
        return out


class MiniXception(nn.Module):
    def __init__(self, num_classes: int = len(EMOTIONS)) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(1, 8, 3, bias=False)
        self.bn1: nn.Module = _bn(8)  # nn.Identity once folded into the convolution
        self.conv2 = nn.Conv2d(8, 8, 3, bias=False)
        self.bn2: nn.Module = _bn(8)
        self.blocks = nn.Sequential(*(_ResidualBlock(c, 2 * c if c > 8 else 16) for c in (8, 16, 32, 64)))
        self.head = nn.Conv2d(128, num_classes, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits; softmax gives the probabilities the Keras model outputs."""
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = self.blocks(x)
        out: torch.Tensor = self.head(x).mean(dim=(2, 3))
        return out


def _fold(conv: nn.Conv2d, bn: nn.Module) -> nn.Conv2d:
    assert isinstance(bn, nn.BatchNorm2d)
    return fuse_conv_bn_eval(conv, bn)


def fold_batchnorm(net: MiniXception) -> MiniXception:
    """An eval-mode copy of ``net`` with each BatchNorm folded into the convolution before it."""
    net = copy.deepcopy(net).eval()
    net.conv1, net.bn1 = _fold(net.conv1, net.bn1), nn.Identity()
    net.conv2, net.bn2 = _fold(net.conv2, net.bn2), nn.Identity()
    for block in net.blocks:
        assert isinstance(block, _ResidualBlock)
        block.shortcut, block.shortcut_bn = _fold(block.shortcut, block.shortcut_bn), nn.Identity()
        block.sep1.pointwise, block.bn1 = _fold(block.sep1.pointwise, block.bn1), nn.Identity()
        block.sep2.pointwise, block.bn2 = _fold(block.sep2.pointwise, block.bn2), nn.Identity()
    return net
