"""Input embeddings: edge poses, lane segments and agent types, each in the centre agent's frame."""

from __future__ import annotations

import torch
from torch import nn

from hybrid.data.features import EDGE_FEATURES, LANE_NODE_FEATURES, NUM_AGENT_TYPES


class PoseEmbedding(nn.Module):
    """MLP over a relative pose (x, y, cos Δθ, sin Δθ in the centre frame): the edge features."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(EDGE_FEATURES, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True), nn.Linear(dim, dim)
        )

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        return self.mlp(pose)


class LaneEmbedding(nn.Module):
    """Linear embedding of a lane segment: its vector and position relative to the centre, attributes."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(LANE_NODE_FEATURES, dim)
        self.norm = nn.LayerNorm(dim)

    def forward(self, vector: torch.Tensor, position: torch.Tensor, attributes: torch.Tensor) -> torch.Tensor:
        return self.norm(self.linear(torch.cat([vector, position, attributes], dim=-1)))


class AgentTypeEmbedding(nn.Module):
    """A learned vector per `AgentType`, added to the temporal summary of an agent."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.table = nn.Embedding(NUM_AGENT_TYPES, dim)

    def forward(self, agent_type: torch.Tensor) -> torch.Tensor:
        return self.table(agent_type)
