"""Per-image, per-channel preprocessing of Sec. III-B, in torch so it runs on the model's device.

For each image and each channel: (i) 5x5 Gaussian blur with sigma 1 (reflect-101 borders, as
OpenCV's default), (ii) standardise by that channel's own mean and standard deviation,
(iii) map into [-1, 1] by ``clamp(z / clip_sigma, -1, 1)``: values within ``clip_sigma`` standard
deviations are scaled linearly, the rare outliers beyond are clipped. The result is zero-centred
for every image, whatever the field's lighting or the camera's gain.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from .netconfig import DEFAULT_CLIP_SIGMA

__all__ = ["Preprocess", "gaussian_kernel", "DEFAULT_CLIP_SIGMA"]


def gaussian_kernel(size: int = 5, sigma: float = 1.0) -> torch.Tensor:
    """Normalised separable 1-D Gaussian of ``size`` taps."""
    half = (size - 1) / 2.0
    x = torch.arange(size, dtype=torch.float64) - half
    k = torch.exp(-(x * x) / (2.0 * sigma * sigma))
    return (k / k.sum()).to(torch.float32)


class Preprocess(nn.Module):
    """uint8-range float images (B, C, H, W) -> preprocessed floats in [-1, 1]."""

    def __init__(self, channels: int, size: int = 5, sigma: float = 1.0,
                 clip_sigma: float = DEFAULT_CLIP_SIGMA, eps: float = 1e-6) -> None:
        super().__init__()
        if size % 2 != 1 or size < 1:
            raise ValueError(f"blur size must be odd and positive, got {size}")
        if not (sigma > 0 and math.isfinite(sigma)) or not clip_sigma > 0:
            raise ValueError(f"sigma and clip_sigma must be positive, got {sigma}, {clip_sigma}")
        k = gaussian_kernel(size, sigma)
        self.kx: torch.Tensor
        self.ky: torch.Tensor
        self.register_buffer("kx", k.view(1, 1, 1, size).repeat(channels, 1, 1, 1), persistent=False)
        self.register_buffer("ky", k.view(1, 1, size, 1).repeat(channels, 1, 1, 1), persistent=False)
        self.channels = channels
        self.pad = size // 2
        self.clip_sigma = float(clip_sigma)
        self.eps = float(eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(self.kx.dtype)
        p = self.pad
        # separable blur; reflect == OpenCV's BORDER_REFLECT_101
        x = nn.functional.conv2d(nn.functional.pad(x, [p, p, 0, 0], mode="reflect"), self.kx,
                                 groups=self.channels)
        x = nn.functional.conv2d(nn.functional.pad(x, [0, 0, p, p], mode="reflect"), self.ky,
                                 groups=self.channels)
        mean = x.mean(dim=(2, 3), keepdim=True)
        std = x.std(dim=(2, 3), keepdim=True, unbiased=False)
        z = (x - mean) / (std + self.eps)
        return torch.clamp(z / self.clip_sigma, -1.0, 1.0)
