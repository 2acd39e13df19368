"""VGG-Face (VGG-16) with the paper's head, for training from the VGG-Face port's weights."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.models import ModelError


class VGGFace(nn.Module):
    """VGG-16 as in the VGG-Face port (conv1_1 ... conv5_3), with the paper's head:
    fully connected 512 -> 512 -> n classes, dropout 0.5 (Quiroz et al. 2022, Section 3.3)."""

    CONVS = (
        (3, 64),
        (64, 64),
        (64, 128),
        (128, 128),
        (128, 256),
        (256, 256),
        (256, 256),
        (256, 512),
        (512, 512),
        (512, 512),
        (512, 512),
        (512, 512),
        (512, 512),
    )
    NAMES = (
        "conv1_1",
        "conv1_2",
        "conv2_1",
        "conv2_2",
        "conv3_1",
        "conv3_2",
        "conv3_3",
        "conv4_1",
        "conv4_2",
        "conv4_3",
        "conv5_1",
        "conv5_2",
        "conv5_3",
    )
    POOL_AFTER = frozenset({"conv1_2", "conv2_2", "conv3_3", "conv4_3", "conv5_3"})

    def __init__(self, num_classes: int = 6) -> None:
        super().__init__()
        for name, (cin, cout) in zip(self.NAMES, self.CONVS, strict=True):
            self.add_module(name, nn.Conv2d(cin, cout, 3, padding=1))
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(512, 512),
            nn.ReLU(),
            nn.Dropout(0.5),
            nn.Linear(512, 512),
            nn.ReLU(),
            nn.Dropout(0.5),
            nn.Linear(512, num_classes),
        )

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The backbone: (n, 3, 224, 224) -> (n, 512) after global average pooling."""
        for name in self.NAMES:
            x = F.relu(getattr(self, name)(x))
            if name in self.POOL_AFTER:
                x = F.max_pool2d(x, 2, 2)
        out: torch.Tensor = x.mean(dim=(2, 3))
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.head(self.features(x))
        return out

    def load_backbone(self, state: dict[str, torch.Tensor]) -> None:
        """Load conv weights from a VGG-Face port state dict (keys ``conv1_1.weight`` ...; fc* ignored)."""
        wanted = {f"{n}.{p}" for n in self.NAMES for p in ("weight", "bias")}
        missing = sorted(wanted - set(state))
        if missing:
            raise ModelError(
                f"not a VGG-Face state dict: missing {', '.join(missing[:4])}" + (" ..." if len(missing) > 4 else "")
            )
        own = self.state_dict()
        for key in wanted:
            if tuple(state[key].shape) != tuple(own[key].shape):
                raise ModelError(
                    f"not a VGG-Face state dict: {key} has shape {tuple(state[key].shape)}, "
                    f"expected {tuple(own[key].shape)}"
                )
        self.load_state_dict({k: state[k] for k in wanted}, strict=False)


VGGFACE_MEAN_RGB = (129.186279296875, 104.76238250732422, 93.59396362304688)
