"""An emotion head on the face recognition network's early layers (``facerec`` models).

The face recognition ResNet (app/pipeline/identity.py: dlib's network as face-api.js publishes it)
was trained to tell millions of faces apart; its early layers describe a face's parts at any
resolution (its descriptors still separate people at 32 px). The expression is in those layers
before the later ones learn to ignore it. This model keeps the network's stem and its first
``depth`` residual blocks frozen, averages their output over a ``grid`` x ``grid`` grid (where on
the face: mouth, eyes, brows) and reads the seven emotions with one linear layer fitted on
labelled faces (``benchmarks/frhead.py``). Input: face-api's 150x150 RGB, padded square.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.types import EMOTIONS

if TYPE_CHECKING:
    from app.pipeline.identity import FaceRecognitionNet

#: the trunk this head reads by default: the stem and the 32- and 64-channel blocks
DEFAULT_DEPTH = 7
DEFAULT_GRID = 3


class FaceRecEmotionNet(nn.Module):
    """(n, 3, 150, 150) face-api-normalised RGB -> (n, classes) logits."""

    def __init__(self, num_classes: int = len(EMOTIONS), depth: int = DEFAULT_DEPTH, grid: int = DEFAULT_GRID) -> None:
        # imported here: app.pipeline.identity imports this package's face-api preprocessing
        from app.pipeline.identity import BLOCKS, _Residual

        super().__init__()
        if not 1 <= depth <= len(BLOCKS):
            raise ValueError(f"depth must be 1..{len(BLOCKS)} residual blocks, got {depth}")
        self.depth, self.grid = depth, grid
        self.stem = nn.Conv2d(3, 32, 7, stride=2)
        self.blocks = nn.Sequential(*(_Residual(cin, cout, down) for _, cin, cout, down in BLOCKS[:depth]))
        self.head = nn.Linear(BLOCKS[depth - 1][2] * grid * grid, num_classes)

    @classmethod
    def from_recognition(cls, net: FaceRecognitionNet, head: nn.Linear, depth: int, grid: int) -> FaceRecEmotionNet:
        """The trunk copied from a face recognition network, with a fitted ``head``."""
        out = cls(head.out_features, depth, grid)
        out.stem.load_state_dict(net.stem.state_dict())
        for mine, theirs in zip(out.blocks, net.blocks, strict=False):
            mine.load_state_dict(theirs.state_dict())
        out.head.load_state_dict(head.state_dict())
        return out.eval()

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The trunk's output pooled on the grid, flattened: (n, channels * grid * grid)."""
        x = F.max_pool2d(F.relu(self.stem(x)), 3, 2)
        return F.adaptive_avg_pool2d(self.blocks(x), self.grid).flatten(1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.head(self.features(x))
        return out
