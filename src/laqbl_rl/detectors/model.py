"""``GaugeCNN``: the learned gauge detector's network (plain torch).

=============  ===============================================================================
input          float32 [n, 3, H, W] in [0, 1] (the hand camera's RGB image; pipe: 60 x 80)
output         float32 [n, C] logits over the classes (pipe: ``("normal", "abnormal")``), already
               divided by the calibration temperature (buffer ``temperature``, 1 until calibrated)
=============  ===============================================================================

Four 3x3 convolutions of stride 2 (receptive field 31 px: the dial's needle and its zones), batch
norm and ReLU, global average pooling (the dial's position in the image varies with the camera's pose),
one linear layer. About 25k parameters with the default widths.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["GaugeCNN"]


class GaugeCNN(nn.Module):
    def __init__(self, num_classes: int = 2, channels: Sequence[int] = (16, 32, 32, 64)):
        super().__init__()
        if num_classes < 2 or not channels:
            raise ValueError(f"GaugeCNN needs >= 2 classes and >= 1 layer, got {num_classes}, {channels}")
        self.num_classes, self.channels = int(num_classes), tuple(int(c) for c in channels)
        layers, c_in = [], 3
        for c in self.channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(c), nn.ReLU()]
            c_in = c
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(c_in, self.num_classes)
        self.register_buffer("temperature", torch.ones(()))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Calibrated logits [n, C] for images [n, 3, H, W] in [0, 1]."""
        return self.uncalibrated(images) / self.temperature

    def uncalibrated(self, images: torch.Tensor) -> torch.Tensor:
        x = self.features(images * 2.0 - 1.0)
        return self.head(x.mean(dim=(-2, -1)))
