"""HiVT's temporal encoder: a Transformer over each agent's observed displacements, own frame."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class TemporalLayer(nn.Module):
    """Pre-norm self-attention and feed-forward; `summary_only` updates just the last token.

    The encoder reads out only the summary token, so its last layer need not update the others.
    """

    def __init__(self, dim: int, num_heads: int, dropout: float) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.norm_attention = nn.LayerNorm(dim)
        self.query = nn.Linear(dim, dim)
        self.key_value = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.norm_feed_forward = nn.LayerNorm(dim)
        self.feed_forward = nn.Sequential(nn.Linear(dim, 4 * dim), nn.ReLU(inplace=True), nn.Linear(4 * dim, dim))
        self.dropout = nn.Dropout(dropout)

    def forward(self, tokens: torch.Tensor, attend: torch.Tensor, summary_only: bool) -> torch.Tensor:
        """`tokens [N, T, D]`, `attend [N, T]` (False for padding) → `[N, T or 1, D]`."""
        n, steps, dim = tokens.shape
        normed = self.norm_attention(tokens)
        if summary_only:
            tokens, queries = tokens[:, -1:], normed[:, -1:]
        else:
            queries = normed
        heads = (n, -1, self.num_heads, dim // self.num_heads)
        query = self.query(queries).view(heads).transpose(1, 2)
        key, value = self.key_value(normed).view(n, steps, 2, self.num_heads, -1).permute(2, 0, 3, 1, 4)
        attended = F.scaled_dot_product_attention(query, key, value, attn_mask=attend[:, None, None, :])
        tokens = tokens + self.dropout(self.out(attended.transpose(1, 2).reshape(n, -1, dim)))
        return tokens + self.dropout(self.feed_forward(self.norm_feed_forward(tokens)))


class TemporalEncoder(nn.Module):
    """Displacements `[N, H, 2]` with a validity mask → one summary vector per agent `[N, D]`.

    A learnable summary token is appended after the last step and read out, so an agent with no
    valid step still gets a (type-only) embedding rather than an all-masked attention.
    """

    def __init__(self, dim: int, num_heads: int, num_layers: int, num_steps: int, dropout: float) -> None:
        super().__init__()
        self.input = nn.Sequential(nn.Linear(2, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True), nn.Linear(dim, dim))
        self.summary_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.position = nn.Parameter(torch.randn(1, num_steps + 1, dim) * 0.02)
        self.layers = nn.ModuleList(TemporalLayer(dim, num_heads, dropout) for _ in range(num_layers))
        self.norm = nn.LayerNorm(dim)

    def forward(self, history: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        n, steps, _ = history.shape
        if steps + 1 != self.position.shape[1]:
            raise ValueError(f"history has {steps} steps, the encoder was built for {self.position.shape[1] - 1}")
        tokens = torch.cat([self.input(history), self.summary_token.expand(n, -1, -1)], dim=1) + self.position
        attend = torch.cat([valid, valid.new_ones(n, 1)], dim=1)
        for index, layer in enumerate(self.layers):
            tokens = layer(tokens, attend, summary_only=index == len(self.layers) - 1)
        return self.norm(tokens[:, -1])
