"""The heterogeneous graph Transformer of the DL stage (paper Sec. III-B), HiVT-shaped."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from hybrid.data.features import Batch
from hybrid.dl.config import ModelConfig
from hybrid.dl.decoder import MLPDecoder
from hybrid.dl.embedding import AgentTypeEmbedding
from hybrid.dl.global_interactor import GlobalInteractor
from hybrid.dl.local_encoder import LocalEncoder
from hybrid.dl.temporal_encoder import TemporalEncoder


@dataclass
class ModelOutput:
    """Per agent of the batch, in its own frame: Laplace location and scale, and mode logits."""

    location: torch.Tensor  # [N, K, F, 2]
    scale: torch.Tensor  # [N, K, F, 2]
    logits: torch.Tensor  # [N, K]


class HeteroGraphTransformer(nn.Module):
    """Temporal encoder → local heterogeneous graph → global interaction → MLP decoder."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.temporal = TemporalEncoder(cfg.dim, cfg.num_heads, cfg.num_temporal_layers, cfg.num_observed, cfg.dropout)
        self.agent_type = AgentTypeEmbedding(cfg.dim)
        self.local = LocalEncoder(cfg.dim, cfg.num_heads, cfg.num_local_layers, cfg.attribute, cfg.stack, cfg.dropout)
        self.global_interactor = GlobalInteractor(cfg.dim, cfg.num_heads, cfg.num_global_layers, cfg.dropout)
        self.decoder = MLPDecoder(cfg.dim, cfg.num_modes, cfg.num_future, cfg.min_scale)
        self.register_buffer("mode_speed_factors", torch.linspace(0.5, 1.3, cfg.num_modes), persistent=False)

    def forward(self, batch: Batch) -> ModelOutput:
        agents = self.temporal(batch.history, batch.history_valid) + self.agent_type(batch.agent_type)
        local = self.local(
            agents,
            batch.agent_neighbors,
            batch.agent_neighbor_valid,
            batch.agent_edge,
            batch.lane_vector,
            batch.lane_edge,
            batch.lane_attr,
            batch.lane_valid,
        )
        interacted = self.global_interactor(local, batch.scene_agents, batch.scene_agent_valid, batch.global_edge)
        location, scale, logits = self.decoder(local, interacted)
        prior = constant_velocity_prior(
            batch.history, batch.history_valid, self.mode_speed_factors, self.cfg.num_future
        )
        return ModelOutput(location=location + prior, scale=scale, logits=logits)


def constant_velocity_prior(
    history: torch.Tensor, valid: torch.Tensor, speed_factors: torch.Tensor, num_future: int
) -> torch.Tensor:
    """[N, K, F, 2] anchors in the agent frame: the current velocity (mean of the last 3 valid displacements)
    extrapolated at K speed factors, one per mode.

    The decoder predicts each mode's residual on top of its anchor, so a freshly initialised model starts
    at a K-speed constant-velocity baseline instead of at zero motion; on a CPU budget of a few thousand
    optimiser steps this is what lets the model spend them on the interaction- and map-driven part.
    """
    recent, recent_valid = history[:, -3:], valid[:, -3:, None].to(history.dtype)
    per_step = (recent * recent_valid).sum(1) / recent_valid.sum(1).clamp(min=1.0)  # [N, 2]
    steps = torch.arange(1, num_future + 1, device=history.device, dtype=history.dtype)
    return per_step[:, None, None] * speed_factors[None, :, None, None] * steps[None, None, :, None]
