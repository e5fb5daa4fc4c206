"""The local heterogeneous graph around every agent and the ways of encoding its heterogeneity (Table 2).

Nodes are agents (temporal embeddings) and lane segments (linear embeddings in the centre frame);
edge features are a pose MLP in the centre frame. Heterogeneity is two independent settings, each a
`Grouping` of the sources registered in `GROUPINGS` (or `none`): `model.attribute`, whose one-hot class is
appended to every source, and `model.stack`, whose classes get one attention block each. The Table 2 rows
are four named combinations (`conf/row/`, named by `ModelConfig.heterogeneity`):

| row                   | attribute appended to the source | attention blocks stacked per |
|-----------------------|----------------------------------|------------------------------|
| `none`                | -                                | - (one block over all)       |
| `type_attr`           | `type`: Lane/Agent one-hot       | - (one block over all)       |
| `dir_attr_type_stack` | `dir`: L/R/F/B one-hot           | `type`: Lane, Agent          |
| `type_attr_dir_stack` | `type`: Lane/Agent one-hot       | `dir`: L, R, F, B            |

A new grouping is a `Grouping` subclass registered in `GROUPINGS`, plus a row yaml naming it.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from hybrid.core.registry import Registry
from hybrid.dl.attention import AggregationLayer
from hybrid.dl.embedding import LaneEmbedding, PoseEmbedding

NO_GROUPING = "none"  # `model.attribute` / `model.stack`: no attribute appended, one block over all sources


class Direction(IntEnum):
    """Quadrant of a source relative to the centre agent's heading."""

    LEFT = 0
    RIGHT = 1
    FRONT = 2
    BACK = 3


class NodeType(IntEnum):
    AGENT = 0
    LANE = 1


class Grouping:
    """A way to class the sources of the local graph (agents first, then lanes, along S)."""

    num_classes: ClassVar[int]
    label: ClassVar[str]  # its classes as Table 2's labels print them, e.g. "L/R/F/B"

    @staticmethod
    def classes(poses: torch.Tensor, num_agents: int) -> torch.Tensor:
        """The class `[N, S]` of each source, from its pose `[N, S, 4]` in the centre frame."""
        raise NotImplementedError


GROUPINGS: Registry[type[Grouping]] = Registry("model.attribute")


def direction_class(relative_position: torch.Tensor) -> torch.Tensor:
    """`[..., 2]` positions in the centre frame (x forward, y left) → `Direction` per source."""
    angle = torch.atan2(relative_position[..., 1], relative_position[..., 0])
    quarter = math.pi / 4
    direction = torch.full_like(angle, int(Direction.BACK), dtype=torch.long)
    direction[angle.abs() <= quarter] = int(Direction.FRONT)
    direction[(angle > quarter) & (angle < 3 * quarter)] = int(Direction.LEFT)
    direction[(angle < -quarter) & (angle > -3 * quarter)] = int(Direction.RIGHT)
    return direction


@GROUPINGS.register("type")
class NodeTypes(Grouping):
    """Agent or lane segment (the paper's node types)."""

    num_classes = len(NodeType)
    label = "Lane/Agent"

    @staticmethod
    def classes(poses: torch.Tensor, num_agents: int) -> torch.Tensor:
        node_type = torch.full(poses.shape[:2], int(NodeType.LANE), dtype=torch.long, device=poses.device)
        node_type[:, :num_agents] = int(NodeType.AGENT)
        return node_type


@GROUPINGS.register("dir")
class Directions(Grouping):
    """The source's quadrant around the centre agent's heading (the paper's directions)."""

    num_classes = len(Direction)
    label = "L/R/F/B"

    @staticmethod
    def classes(poses: torch.Tensor, num_agents: int) -> torch.Tensor:
        return direction_class(poses[..., :2])


def grouping(name: str) -> type[Grouping] | None:
    """The registered grouping `name`, None for `none`."""
    return None if name == NO_GROUPING else GROUPINGS[name]


class LocalEncoder(nn.Module):
    """Updates every agent from its local agents and lane segments (eqs. 1 and 2)."""

    def __init__(self, dim: int, num_heads: int, num_layers: int, attribute: str, stack: str, dropout: float) -> None:
        super().__init__()
        self.attribute, self.stack = grouping(attribute), grouping(stack)
        self.lane_embedding = LaneEmbedding(dim)
        self.edge_embedding = PoseEmbedding(dim)
        source_dim = 2 * dim + (self.attribute.num_classes if self.attribute is not None else 0)
        num_stacked = self.stack.num_classes if self.stack is not None else 1
        self.layers = nn.ModuleList(
            AggregationLayer(dim, source_dim, num_stacked, num_heads, dropout) for _ in range(num_layers)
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
        """The one-hot appended to each source `[N, S, W]` (an empty list without an attribute)."""
        if self.attribute is None:
            return []
        classes = self.attribute.classes(poses, num_agents)
        return [F.one_hot(classes, self.attribute.num_classes).to(poses.dtype)]

    def _membership(self, poses: torch.Tensor, mask: torch.Tensor, num_agents: int) -> torch.Tensor:
        """Which stacked class each source belongs to: `[N, S, G]`, all False for padding."""
        if self.stack is None:
            return mask[..., None]
        classes = self.stack.classes(poses, num_agents)
        return mask[..., None] & (classes[..., None] == torch.arange(self.stack.num_classes, device=mask.device))
