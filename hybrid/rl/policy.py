"""Policies for SB3's MultiInputPolicy: vanilla (an MLP over the flattened observation) and the paper's
Transformer extractor, each registered in `POLICIES` under its `policy.name` (a new policy is a
`PolicyExtractor` subclass registered there plus a `conf/policy/` yaml).

The Transformer extractor embeds the motion state M_i, every lane node N_p and (with
`policy.context=lanes_agents`) every other agent with pointwise linear layers (1×1 convolutions), encodes
the context with a Transformer encoder, and decodes it with the motion embedding as the query
(Q = M_i, K/V = context). The paper's K/V are the lane nodes alone (`policy.context=lanes`, the default);
`lanes_agents` adds the other agents of the simulated group as tokens (our variant: the policy then sees
whom it may collide with, which the paper's policy learns only through the reward). With
`lane_tokens=lane` (default) the node embeddings of each lane are max-pooled into one lane token
(VectorNet-style), which cuts the context from Lm·P to Lm tokens and the attention cost ~P²-fold;
`lane_tokens=node` keeps one token per node, as literally described in the paper.
Padded lane nodes and agents are removed with key-padding masks; one learned, never-masked "empty"
context token keeps attention defined when a sub-scene has no lanes and no other agents.
SB3's MlpExtractor (`net_arch`) then puts the actor and critic heads on top.
On CPU the attention runs on PyTorch's math kernel (`policy.cpu_attention_kernel=math`): with ~17 masked
tokens the fused flash kernel makes the PPO update about 1.4× and PPO end to end about 1.25× slower
(benchmarks/bench_rl.py measures PPO both ways).
With `lean_forward` (the default) the same layers' parameters run through a short functional forward
(`_lean_forward`) instead of nn.TransformerEncoder/Decoder: the same math (pre-norm layers, ReLU feed-forward,
masked softmax attention), without nn.MultiheadAttention's per-call argument checks and mask conversions,
and the decoder's self-attention over its single query token reduces to the value projection exactly
(softmax over one key is 1). State dicts are the same either way.
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from typing import Any, ClassVar

import gymnasium as gym
import torch
import torch.nn.functional as F
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn.attention import SDPBackend, sdpa_kernel

from hybrid.core.registry import Registry
from hybrid.rl.config import PolicyConfig


class PolicyExtractor(BaseFeaturesExtractor):
    """A policy of `policy.name`: SB3 builds it from the observation space and the `policy.*` keys it names."""

    table_name: ClassVar[str]  # the policy in Table 3's row names (`<table_name>`, `<table_name>_kin`)
    config_keys: ClassVar[tuple[str, ...]]  # the `policy.*` keys passed to __init__ as keyword arguments


POLICIES: Registry[type[PolicyExtractor]] = Registry("policy.name")


def _pointwise(in_features: int, dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_features, dim), nn.ReLU(), nn.Linear(dim, dim))


@POLICIES.register("transformer")
class SubSceneTransformer(PolicyExtractor):
    """Cross-attention from the agent's motion state to its sub-scene context; output [B, dim]."""

    table_name = "transformer"
    config_keys = (
        "dim",
        "num_heads",
        "num_encoder_layers",
        "num_decoder_layers",
        "feedforward_dim",
        "lane_tokens",
        "cpu_attention_kernel",
        "context",
        "lean_forward",
    )

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        dim: int = 64,
        num_heads: int = 4,
        num_encoder_layers: int = 2,
        num_decoder_layers: int = 2,
        feedforward_dim: int = 128,
        lane_tokens: str = "lane",
        cpu_attention_kernel: str = "math",
        context: str = "lanes",
        lean_forward: bool = True,
    ) -> None:
        super().__init__(observation_space, features_dim=dim)
        self.with_agents = context == "lanes_agents"
        spaces = observation_space.spaces
        self.motion_embed = _pointwise(spaces["motion"].shape[-1], dim)
        self.pool_lanes = lane_tokens == "lane"
        self.math_kernel_on_cpu = cpu_attention_kernel == "math"
        self.node_embed = nn.Sequential(nn.Linear(spaces["lanes"].shape[-1], dim), nn.ReLU())
        self.lane_embed = nn.Linear(dim, dim)
        self.agent_embed = _pointwise(spaces["agents"].shape[-1], dim) if self.with_agents else None
        self.context_type = nn.Parameter(torch.zeros(3, dim))  # empty token, lane node, agent
        nn.init.normal_(self.context_type, std=0.02)

        def layer(kind: type[nn.Module]) -> nn.Module:
            return kind(dim, num_heads, feedforward_dim, dropout=0.0, batch_first=True, norm_first=True)

        self.encoder = (
            nn.TransformerEncoder(layer(nn.TransformerEncoderLayer), num_encoder_layers, enable_nested_tensor=False)
            if num_encoder_layers > 0
            else None
        )
        self.decoder = nn.TransformerDecoder(layer(nn.TransformerDecoderLayer), num_decoder_layers)
        self.norm = nn.LayerNorm(dim)
        self.num_heads = num_heads
        self.lean_forward = lean_forward

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        context, padding, motion = self._tokens(observations)
        if self.lean_forward:
            return self._lean_forward(context, padding, motion)
        on_cpu = motion.device.type == "cpu"
        with sdpa_kernel(SDPBackend.MATH) if on_cpu and self.math_kernel_on_cpu else nullcontext():
            if self.encoder is not None:
                context = self.encoder(context, src_key_padding_mask=padding)
            decoded = self.decoder(motion, context, memory_key_padding_mask=padding)
        return self.norm(decoded[:, 0])

    def _tokens(self, observations: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Context tokens [B, T, d], their padding flags [B, T] (True: ignore) and the query [B, 1, d]."""
        motion = self.motion_embed(observations["motion"]).unsqueeze(1)  # [B, 1, d]
        nodes = self.node_embed(observations["lanes"])  # [B, Lm, P, d]
        lane_padding = observations["lanes_mask"] < 0.5  # [B, Lm]
        if self.pool_lanes:
            lanes = self.lane_embed(nodes.max(dim=2).values)
        else:
            lanes = self.lane_embed(nodes.flatten(1, 2))
            lane_padding = lane_padding.repeat_interleave(nodes.shape[2], dim=1)
        lanes = lanes + self.context_type[1]
        batch = motion.shape[0]
        tokens = [self.context_type[0].expand(batch, 1, -1), lanes]
        masks = [torch.zeros(batch, 1, dtype=torch.bool, device=motion.device), lane_padding]
        if self.agent_embed is not None:
            tokens.append(self.agent_embed(observations["agents"]) + self.context_type[2])
            masks.append(observations["agents_mask"] < 0.5)
        context, padding = torch.cat(tokens, dim=1), torch.cat(masks, dim=1)
        return context, padding, motion

    def _attend(
        self, query: torch.Tensor, keys: torch.Tensor, values: torch.Tensor, bias: torch.Tensor
    ) -> torch.Tensor:
        """Multi-head softmax attention [B, Q, d] with an additive key bias [B, 1, 1, T] (0 or -inf)."""
        batch, length, dim = query.shape
        heads = self.num_heads

        def split(x: torch.Tensor) -> torch.Tensor:
            return x.view(batch, -1, heads, dim // heads).transpose(1, 2)

        q, k, v = split(query), split(keys), split(values)
        scores = torch.matmul(q * (dim // heads) ** -0.5, k.transpose(-2, -1)) + bias
        return torch.matmul(scores.softmax(dim=-1), v).transpose(1, 2).reshape(batch, length, dim)

    def _lean_forward(self, context: torch.Tensor, padding: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        """The encoder and decoder stacks, functionally, on the layers' own parameters (module docstring)."""
        bias = torch.zeros(padding.shape, dtype=context.dtype, device=context.device)
        bias = bias.masked_fill(padding, float("-inf"))[:, None, None, :]
        dim = context.shape[-1]
        for layer in self.encoder.layers if self.encoder is not None else ():
            attention = layer.self_attn
            q, k, v = F.linear(layer.norm1(context), attention.in_proj_weight, attention.in_proj_bias).chunk(3, -1)
            context = context + attention.out_proj(self._attend(q, k, v, bias))
            context = context + layer.linear2(F.relu(layer.linear1(layer.norm2(context))))
        x = motion
        for layer in self.decoder.layers:
            attention = layer.self_attn  # one query token: its softmax weight is 1, the output is its value
            value = F.linear(layer.norm1(x), attention.in_proj_weight[2 * dim :], attention.in_proj_bias[2 * dim :])
            x = x + attention.out_proj(value)
            attention = layer.multihead_attn
            weight, in_bias = attention.in_proj_weight, attention.in_proj_bias
            q = F.linear(layer.norm2(x), weight[:dim], in_bias[:dim])
            k, v = F.linear(context, weight[dim:], in_bias[dim:]).chunk(2, -1)
            x = x + attention.out_proj(self._attend(q, k, v, bias))
            x = x + layer.linear2(F.relu(layer.linear1(layer.norm3(x))))
        return self.norm(x[:, 0])


@POLICIES.register("mlp")
class KeyWiseMLP(PolicyExtractor):
    """Vanilla PPO's first layer: each observation group (motion, lanes + mask, and with
    `policy.context=lanes_agents` agents + mask) flattened and embedded by its own linear layer + ReLU,
    then concatenated; output [B, groups·dim].

    SB3's CombinedExtractor (everything flattened into one vector) leaves the 13 motion numbers, the goal
    among them, 2% of the ~530 inputs: its critic's explained variance went negative and the trained
    policy ended worse than its initialisation (val minADE 3.56 vs 2.47, vanilla_kin, seed 0; key-wise
    2.21 vs 2.50)."""

    table_name = "vanilla"
    config_keys = ("dim", "context")
    all_groups = (("motion",), ("lanes", "lanes_mask"), ("agents", "agents_mask"))

    def __init__(self, observation_space: gym.spaces.Dict, dim: int = 64, context: str = "lanes") -> None:
        groups = self.all_groups if context == "lanes_agents" else self.all_groups[:2]
        super().__init__(observation_space, features_dim=dim * len(groups))
        self.groups = groups
        spaces = observation_space.spaces
        self.embed = nn.ModuleList(
            nn.Sequential(nn.Linear(sum(math.prod(spaces[key].shape) for key in keys), dim), nn.ReLU())
            for keys in self.groups
        )

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat(
            [
                embed(torch.cat([observations[key].flatten(1) for key in keys], dim=1))
                for embed, keys in zip(self.embed, self.groups, strict=True)
            ],
            dim=1,
        )


def policy_kwargs(cfg: PolicyConfig) -> dict[str, Any]:
    """Keyword arguments of SB3's MultiInputPolicy: the extractor registered as `policy.name` and its keys."""
    extractor = POLICIES[cfg.name]
    net_arch = {"pi": list(cfg.net_arch), "vf": list(cfg.net_arch)}
    return {
        "features_extractor_class": extractor,
        "features_extractor_kwargs": {key: getattr(cfg, key) for key in extractor.config_keys},
        "net_arch": net_arch,
        "log_std_init": cfg.log_std_init,
    }
