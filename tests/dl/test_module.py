"""The optimiser recipe of `TrajectoryModule`: HiVT's weight decay by parameter shape."""

from __future__ import annotations

from torch import nn

from hybrid.dl.attention import TypedAttention
from hybrid.dl.config import ModelConfig
from hybrid.dl.model import HeteroGraphTransformer
from hybrid.dl.module import decay_groups


def test_decay_reaches_the_typed_attention_weights_and_spares_vectors():
    model = HeteroGraphTransformer(ModelConfig(dim=16, num_heads=2))
    decay, no_decay = decay_groups(model)
    decayed, spared = {id(p) for p in decay}, {id(p) for p in no_decay}
    assert len(decayed) + len(spared) == len(list(model.parameters())) and not decayed & spared
    attention = [m for m in model.modules() if isinstance(m, TypedAttention)]
    assert len(attention) == 3  # one local layer, two global layers
    for module in attention:
        for weight in (module.query_weight, module.key_weight, module.value_weight):
            assert weight.ndim == 3 and id(weight) in decayed
        assert id(module.query_bias) in spared and id(module.value_bias) in spared
    for module in model.modules():
        if isinstance(module, nn.Linear):
            assert id(module.weight) in decayed and id(module.bias) in spared
        if isinstance(module, nn.LayerNorm | nn.Embedding):
            assert all(id(p) in spared for p in module.parameters())
    assert id(model.temporal.summary_token) in spared and id(model.temporal.position) in spared
