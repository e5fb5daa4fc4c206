"""HiVT's MLP decoder: K modes of Laplace trajectories in the agent frame, plus mode logits."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class MLPDecoder(nn.Module):
    """`local [N, D]`, `global [N, D]` → location and scale `[N, K, F, 2]`, logits `[N, K]`."""

    def __init__(self, dim: int, num_modes: int, num_future: int, min_scale: float) -> None:
        super().__init__()
        self.num_modes, self.num_future, self.min_scale = num_modes, num_future, min_scale
        self.mode_projection = nn.Linear(dim, num_modes * dim)  # one global embedding per mode
        self.aggregate = nn.Sequential(nn.Linear(2 * dim, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True))
        self.location = nn.Sequential(
            nn.Linear(dim, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True), nn.Linear(dim, 2 * num_future)
        )
        self.scale = nn.Sequential(
            nn.Linear(dim, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True), nn.Linear(dim, 2 * num_future)
        )
        self.logit = nn.Sequential(nn.Linear(dim, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True), nn.Linear(dim, 1))

    def forward(
        self, local_embedding: torch.Tensor, global_embedding: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        n, dim = local_embedding.shape
        modes = self.mode_projection(global_embedding).view(n, self.num_modes, dim)
        hidden = self.aggregate(torch.cat([local_embedding[:, None].expand(-1, self.num_modes, -1), modes], -1))
        location = self.location(hidden).view(n, self.num_modes, self.num_future, 2)
        scale = F.elu(self.scale(hidden), alpha=1.0).view(n, self.num_modes, self.num_future, 2) + 1.0
        return location, scale + self.min_scale, self.logit(hidden).squeeze(-1)
