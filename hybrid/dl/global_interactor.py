"""HiVT's global interaction: every agent attends to all agents of its scene, with relative poses."""

from __future__ import annotations

import torch
from torch import nn

from hybrid.dl.attention import AggregationLayer
from hybrid.dl.embedding import PoseEmbedding


class GlobalInteractor(nn.Module):
    """Message passing across the local graphs: K and V = concat(agent embedding, pose MLP)."""

    def __init__(self, dim: int, num_heads: int, num_layers: int, dropout: float) -> None:
        super().__init__()
        self.pose_embedding = PoseEmbedding(dim)
        self.layers = nn.ModuleList(AggregationLayer(dim, 2 * dim, 1, num_heads, dropout) for _ in range(num_layers))

    def forward(
        self,
        agents: torch.Tensor,  # [N, D]
        scene_agents: torch.Tensor,  # [N, Amax] index into agents
        scene_agent_mask: torch.Tensor,  # [N, Amax]
        global_edge: torch.Tensor,  # [N, Amax, 4] pose of each scene agent in the centre's frame
    ) -> torch.Tensor:
        edges = self.pose_embedding(global_edge)
        for layer in self.layers:
            sources = torch.cat([agents[scene_agents], edges], dim=-1)
            agents = layer(agents, sources, scene_agent_mask[..., None])
        return agents
