"""Attention of a centre node over its typed source nodes (eq. 1) and the combination (eq. 2).

Every type `d` has its own W_Q, W_K, W_V. Rather than projecting each of the `S` sources to keys
and values (`S x Ds x D` per type), the query is mapped back into source space,
`q_d W_d^K^T`, and the sources are pooled before the value projection:

    softmax(q_d (x W_d^K)^T) (x W_d^V) = (softmax((q_d W_d^K^T) x^T) x) W_d^V

which is eq. 1 exactly (a key bias would shift every score of a type alike, so there is none),
at a fraction of the cost when `S` is large. Dropout acts on the aggregated update, not on the
`[M, G x H, S]` attention weights: drawing that many Bernoulli samples costs ~5% of a CPU step.

Dense padded tensors with masks: a centre whose sources of a type are all masked aggregates zero
for it instead of NaN.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def _grouped_parameter(num_types: int, fan_in: int, fan_out: int) -> nn.Parameter:
    """Per-type weight matrices `[G, fan_in, fan_out]`, initialised like `nn.Linear`."""
    bound = 1.0 / math.sqrt(fan_in)
    return nn.Parameter(torch.empty(num_types, fan_in, fan_out).uniform_(-bound, bound))


class TypedAttention(nn.Module):
    """Eq. 1 for `G` types at once, then eq. 2: ω = softmax_d(MLP(v_aggr^d)), Σ_d ω_d v_aggr^d.

    A type without any source for a centre gets zero weight, so it does not dilute the others.
    With one type ω = 1 and this is plain multi-head attention.
    """

    def __init__(self, dim: int, source_dim: int, num_types: int, num_heads: int) -> None:
        super().__init__()
        self.num_types, self.num_heads = num_types, num_heads
        self.query_weight = _grouped_parameter(num_types, dim, dim)
        self.query_bias = nn.Parameter(torch.zeros(num_types, dim))
        self.key_weight = _grouped_parameter(num_types, source_dim, dim)
        self.value_weight = _grouped_parameter(num_types, source_dim, dim)
        self.value_bias = nn.Parameter(torch.zeros(num_types, dim))
        self.type_score = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(inplace=True), nn.Linear(dim, 1))

    def forward(self, centre: torch.Tensor, sources: torch.Tensor, membership: torch.Tensor) -> torch.Tensor:
        """`centre [M, D]`, `sources [M, S, Ds]`, `membership [M, S, G]` (valid and of type g) → `[M, D]`."""
        m, s, source_dim = sources.shape
        g, h = self.num_types, self.num_heads
        head_dim = centre.shape[-1] // h
        query = (torch.einsum("md,gde->mge", centre, self.query_weight) + self.query_bias).view(m, g, h, head_dim)
        key_weight = self.key_weight.view(g, source_dim, h, head_dim)
        query_in_source_space = torch.einsum("mghe,gihe->mghi", query, key_weight).reshape(m, g * h, source_dim)
        scores = torch.bmm(query_in_source_space, sources.transpose(1, 2)).view(m, g, h, s) / math.sqrt(head_dim)
        mask = membership.permute(0, 2, 1)[:, :, None, :]  # [M, G, 1, S]
        scores = scores.masked_fill(~mask, torch.finfo(scores.dtype).min)
        weights = torch.softmax(scores, dim=-1) * mask  # all-masked types become zeros
        pooled = torch.bmm(weights.view(m, g * h, s), sources).view(m, g, h, source_dim)
        value_weight = self.value_weight.view(g, source_dim, h, head_dim)
        aggregated = torch.einsum("mghi,gihe->mghe", pooled, value_weight)
        aggregated = aggregated + self.value_bias.view(g, h, head_dim) * weights.sum(-1, keepdim=True)
        aggregated = aggregated.reshape(m, g, -1)
        if g == 1:
            return aggregated[:, 0]
        present = membership.any(dim=1)  # [M, G]
        type_scores = self.type_score(aggregated).squeeze(-1)
        omega = torch.softmax(type_scores.masked_fill(~present, torch.finfo(scores.dtype).min), dim=1) * present
        return (omega[..., None] * aggregated).sum(1)


class AggregationLayer(nn.Module):
    """Typed aggregation added to the centre (eq. 2), then norm and a feed-forward block."""

    def __init__(self, dim: int, source_dim: int, num_types: int, num_heads: int, dropout: float) -> None:
        super().__init__()
        self.aggregate = TypedAttention(dim, source_dim, num_types, num_heads)
        self.norm_aggregate = nn.LayerNorm(dim)
        self.feed_forward = nn.Sequential(nn.Linear(dim, 4 * dim), nn.ReLU(inplace=True), nn.Linear(4 * dim, dim))
        self.norm_feed_forward = nn.LayerNorm(dim)
        self.dropout = nn.Dropout(dropout)

    def forward(self, centre: torch.Tensor, sources: torch.Tensor, membership: torch.Tensor) -> torch.Tensor:
        centre = self.norm_aggregate(centre + self.dropout(self.aggregate(centre, sources, membership)))
        return self.norm_feed_forward(centre + self.dropout(self.feed_forward(centre)))
