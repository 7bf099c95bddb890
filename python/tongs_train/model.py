"""GPD's 15-channel LeNet (GPD SPEC (d); nn/lenet.h) in PyTorch.

conv1 15->20 5x5, max-pool 2, conv2 20->50 5x5, max-pool 2, NO activation after the convolutions,
flatten in GPD's HWC order (feature (r*12+q)*50 + c), ip1 7200->500 + ReLU, ip2 500->2;
score = logit1 - logit0.

Input normalisation. tongs' SIMD network reads the uint8 pixels as floats 0..255 without
scaling (as GPD's Eigen path does). Training works on x' = (x - mean_c) * scale for conditioning;
because conv1 is linear with no padding, conv1(x') = conv1 with W' = W * scale and
b' = b - scale * sum_{c,kh,kw} W[o,c,kh,kw] * mean_c applied to the raw x, so export folds the
normalisation into conv1 (fold_input_normalisation) and the shipped net takes raw pixels.
Dropout on the hidden layer (training only) is the identity at inference and needs no export.
"""
from __future__ import annotations

import torch
from torch import nn


class LeNet15(nn.Module):
    def __init__(self, dropout: float = 0.5, scale: float = 1.0 / 255.0, mean=None):
        super().__init__()
        self.conv1 = nn.Conv2d(15, 20, 5)
        self.conv2 = nn.Conv2d(20, 50, 5)
        self.ip1 = nn.Linear(7200, 500)
        self.ip2 = nn.Linear(500, 2)
        self.drop = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.register_buffer("in_scale", torch.tensor(float(scale)))
        self.register_buffer("in_mean", torch.zeros(15) if mean is None else torch.as_tensor(mean, dtype=torch.float32))

    def features(self, x_raw: torch.Tensor) -> torch.Tensor:
        """x_raw: (n, 15, 60, 60) float pixels 0..255 -> (n, 7200) in GPD's HWC flatten order."""
        x = (x_raw - self.in_mean.view(1, 15, 1, 1)) * self.in_scale
        x = nn.functional.max_pool2d(self.conv1(x), 2)
        x = nn.functional.max_pool2d(self.conv2(x), 2)  # (n, 50, 12, 12)
        return x.permute(0, 2, 3, 1).reshape(x.shape[0], 7200)  # index (r*12+q)*50 + c

    def forward(self, x_raw: torch.Tensor) -> torch.Tensor:
        """Logits (n, 2)."""
        h = torch.relu(self.ip1(self.features(x_raw)))
        return self.ip2(self.drop(h))


def fold_input_normalisation(model: LeNet15):
    """conv1 weight/bias acting on raw 0..255 pixels (float64 arithmetic, then float32)."""
    w = model.conv1.weight.detach().double()
    b = model.conv1.bias.detach().double()
    s = float(model.in_scale)
    m = model.in_mean.detach().double()
    w_raw = w * s
    b_raw = b - (w_raw * m.view(1, 15, 1, 1)).sum(dim=(1, 2, 3))
    return w_raw.float(), b_raw.float()
