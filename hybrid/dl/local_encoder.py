"""The local heterogeneous graph around every agent and the four Table 2 ways of encoding it.

Nodes are agents (temporal embeddings) and lane segments (linear embeddings in the centre frame);
edge features are a pose MLP in the centre frame. `heterogeneity` picks the Table 2 row:

| variant               | attribute appended to the source | attention blocks stacked per |
|-----------------------|----------------------------------|------------------------------|
| `none`                | -                                | - (one block over all)       |
| `type_attr`           | Lane/Agent one-hot               | - (one block over all)       |
| `dir_attr_type_stack` | L/R/F/B one-hot                  | node type: Lane, Agent       |
| `type_attr_dir_stack` | Lane/Agent one-hot               | direction: L, R, F, B        |
"""

from __future__ import annotations

import math
from enum import IntEnum

import torch
import torch.nn.functional as F
from torch import nn

from hybrid.dl.attention import AggregationLayer
from hybrid.dl.embedding import LaneEmbedding, PoseEmbedding


class Direction(IntEnum):
    """Quadrant of a source relative to the centre agent's heading."""

    LEFT = 0
    RIGHT = 1
    FRONT = 2
    BACK = 3


class NodeType(IntEnum):
    AGENT = 0
    LANE = 1


_ATTRIBUTE_WIDTH = {
    "none": 0,
    "type_attr": len(NodeType),
    "dir_attr_type_stack": len(Direction),
    "type_attr_dir_stack": len(NodeType),
}
_NUM_STACKED = {"none": 1, "type_attr": 1, "dir_attr_type_stack": len(NodeType), "type_attr_dir_stack": len(Direction)}


def direction_class(relative_position: torch.Tensor) -> torch.Tensor:
    """`[..., 2]` positions in the centre frame (x forward, y left) → `Direction` per source."""
    angle = torch.atan2(relative_position[..., 1], relative_position[..., 0])
    quarter = math.pi / 4
    direction = torch.full_like(angle, int(Direction.BACK), dtype=torch.long)
    direction[angle.abs() <= quarter] = int(Direction.FRONT)
    direction[(angle > quarter) & (angle < 3 * quarter)] = int(Direction.LEFT)
    direction[(angle < -quarter) & (angle > -3 * quarter)] = int(Direction.RIGHT)
    return direction


class LocalEncoder(nn.Module):
    """Updates every agent from its local agents and lane segments (eqs. 1 and 2)."""

    def __init__(self, dim: int, num_heads: int, num_layers: int, heterogeneity: str, dropout: float) -> None:
        super().__init__()
        if heterogeneity not in _NUM_STACKED:
            raise ValueError(f"unknown heterogeneity {heterogeneity!r}; expected one of {list(_NUM_STACKED)}")
        self.heterogeneity = heterogeneity
        self.lane_embedding = LaneEmbedding(dim)
        self.edge_embedding = PoseEmbedding(dim)
        source_dim = 2 * dim + _ATTRIBUTE_WIDTH[heterogeneity]
        self.layers = nn.ModuleList(
            AggregationLayer(dim, source_dim, _NUM_STACKED[heterogeneity], num_heads, dropout)
            for _ in range(num_layers)
        )

    def forward(
        self,
        agents: torch.Tensor,  # [N, D] temporal embeddings, also the centres
        agent_neighbors: torch.Tensor,  # [N, Ka] index into agents
        agent_mask: torch.Tensor,  # [N, Ka]
        agent_edge: torch.Tensor,  # [N, Ka, 4]
        lane_vector: torch.Tensor,  # [N, Kl, 2]
        lane_edge: torch.Tensor,  # [N, Kl, 4]
        lane_attr: torch.Tensor,  # [N, Kl, 8]
        lane_mask: torch.Tensor,  # [N, Kl]
    ) -> torch.Tensor:
        lanes = self.lane_embedding(lane_vector, lane_edge[..., :2], lane_attr)
        poses = torch.cat([agent_edge, lane_edge], dim=1)  # agents first, then lanes, in every [N, S] tensor
        edges = self.edge_embedding(poses)
        attributes = self._attributes(poses, agent_mask.shape[1])
        membership = self._membership(poses, torch.cat([agent_mask, lane_mask], dim=1), agent_mask.shape[1])
        centre = agents
        for layer in self.layers:
            nodes = torch.cat([centre[agent_neighbors], lanes], dim=1)
            centre = layer(centre, torch.cat([nodes, *attributes, edges], dim=-1), membership)
        return centre

    def _attributes(self, poses: torch.Tensor, num_agents: int) -> list[torch.Tensor]:
        """The one-hot appended to each source `[N, S, W]` (an empty list when the variant appends none)."""
        if self.heterogeneity == "none":
            return []
        if self.heterogeneity == "dir_attr_type_stack":
            return [F.one_hot(direction_class(poses[..., :2]), len(Direction)).to(poses.dtype)]
        return [F.one_hot(self._node_types(poses, num_agents), len(NodeType)).to(poses.dtype)]

    @staticmethod
    def _node_types(poses: torch.Tensor, num_agents: int) -> torch.Tensor:
        node_type = torch.full(poses.shape[:2], int(NodeType.LANE), dtype=torch.long, device=poses.device)
        node_type[:, :num_agents] = int(NodeType.AGENT)
        return node_type

    def _membership(self, poses: torch.Tensor, mask: torch.Tensor, num_agents: int) -> torch.Tensor:
        """Which stacked type each source belongs to: `[N, S, G]`, all False for padding."""
        if self.heterogeneity == "dir_attr_type_stack":
            classes, num_classes = self._node_types(poses, num_agents), len(NodeType)
        elif self.heterogeneity == "type_attr_dir_stack":
            classes, num_classes = direction_class(poses[..., :2]), len(Direction)
        else:
            return mask[..., None]
        return mask[..., None] & (classes[..., None] == torch.arange(num_classes, device=mask.device))
