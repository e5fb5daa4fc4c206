import dataclasses

import numpy as np
import pytest
import torch
from dl_scenes import make_scene, transform_scene

from hybrid.data.features import Batch, collate, featurise
from hybrid.dl.attention import TypedAttention
from hybrid.dl.config import ModelConfig
from hybrid.dl.local_encoder import Direction, direction_class
from hybrid.dl.model import HeteroGraphTransformer

# the Table 2 rows (conf/row/): (model.attribute, model.stack) by name
HETEROGENEITY = {
    "none": ("none", "none"),
    "type_attr": ("type", "none"),
    "dir_attr_type_stack": ("dir", "type"),
    "type_attr_dir_stack": ("type", "dir"),
}


def build(heterogeneity: str = "type_attr_dir_stack", seed: int = 0, **overrides) -> HeteroGraphTransformer:
    torch.manual_seed(seed)
    attribute, stack = HETEROGENEITY[heterogeneity]
    cfg = ModelConfig(attribute=attribute, stack=stack, num_temporal_layers=1, num_global_layers=1, **overrides)
    assert cfg.heterogeneity == heterogeneity
    return HeteroGraphTransformer(cfg).eval()


def batch_of(*scenes, **graph):
    return collate([(i, featurise(s, **graph)) for i, s in enumerate(scenes)])


@pytest.mark.parametrize("heterogeneity", HETEROGENEITY)
def test_output_shapes(heterogeneity):
    model = build(heterogeneity)
    batch = batch_of(make_scene(0), make_scene(1, with_map=False))
    output = model(batch)
    n = batch.num_agents
    assert output.location.shape == (n, 6, 30, 2)
    assert output.scale.shape == (n, 6, 30, 2)
    assert output.logits.shape == (n, 6)
    assert torch.all(output.scale > 0)
    assert torch.isfinite(output.location).all() and torch.isfinite(output.logits).all()


def test_variants_differ_in_structure_and_output():
    batch = batch_of(make_scene(2, num_agents=10, num_roads=4))
    structures, outputs = {}, {}
    for heterogeneity in HETEROGENEITY:
        model = build(heterogeneity)
        structures[heterogeneity] = {name: tuple(p.shape) for name, p in model.local.named_parameters()}
        with torch.no_grad():
            outputs[heterogeneity] = model(batch).location
    names = list(HETEROGENEITY)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert structures[a] != structures[b], (a, b)
            assert not torch.allclose(outputs[a], outputs[b]), (a, b)
    stacked = {h: structures[h]["layers.0.aggregate.query_weight"][0] for h in names}  # [G, D, D]: W_Q per type
    assert stacked == {"none": 1, "type_attr": 1, "dir_attr_type_stack": 2, "type_attr_dir_stack": 4}
    source_width = {h: structures[h]["layers.0.aggregate.key_weight"][1] for h in names}  # [G, Ds, D]
    dim = 64
    assert source_width == {
        "none": 2 * dim,
        "type_attr": 2 * dim + 2,
        "dir_attr_type_stack": 2 * dim + 4,
        "type_attr_dir_stack": 2 * dim + 2,
    }


def test_direction_classes_are_quadrants_of_the_centre_heading():
    points = torch.tensor([[5.0, 0.5], [0.5, 5.0], [0.5, -5.0], [-5.0, 0.5]])
    expected = [Direction.FRONT, Direction.LEFT, Direction.RIGHT, Direction.BACK]
    assert direction_class(points).tolist() == [int(d) for d in expected]


@pytest.mark.parametrize("heterogeneity", HETEROGENEITY)
def test_rotation_and_translation_invariance(heterogeneity):
    model = build(heterogeneity)
    scene = make_scene(3, num_agents=9, num_roads=4)
    moved = transform_scene(scene, angle=-1.3, translation=(220.0, 75.0))
    with torch.no_grad():
        a, b = model(batch_of(scene)), model(batch_of(moved))
    torch.testing.assert_close(a.location, b.location, atol=1e-4, rtol=0)
    torch.testing.assert_close(a.logits, b.logits, atol=1e-4, rtol=0)


def pad_with_garbage(batch: Batch, extra: int, seed: int = 0) -> Batch:
    """The same batch with `extra` masked-out agent, lane and scene slots full of random values."""
    g = torch.Generator().manual_seed(seed)
    n = batch.num_agents

    def grow(tensor: torch.Tensor, fill: torch.Tensor) -> torch.Tensor:
        return torch.cat([tensor, fill], dim=1)

    def noise(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g) * 30

    def index(width: int) -> torch.Tensor:
        return torch.randint(0, n, (n, width), generator=g)

    masked = torch.zeros(n, extra, dtype=torch.bool)
    return dataclasses.replace(
        batch,
        agent_neighbors=grow(batch.agent_neighbors, index(extra)),
        agent_neighbor_valid=grow(batch.agent_neighbor_valid, masked),
        agent_edge=grow(batch.agent_edge, noise(n, extra, 4)),
        lane_vector=grow(batch.lane_vector, noise(n, extra, 2)),
        lane_edge=grow(batch.lane_edge, noise(n, extra, 4)),
        lane_attr=grow(batch.lane_attr, noise(n, extra, 8)),
        lane_valid=grow(batch.lane_valid, masked),
        scene_agents=grow(batch.scene_agents, index(extra)),
        scene_agent_valid=grow(batch.scene_agent_valid, masked),
        global_edge=grow(batch.global_edge, noise(n, extra, 4)),
    )


@pytest.mark.parametrize("heterogeneity", HETEROGENEITY)
def test_padded_agents_and_lanes_change_nothing(heterogeneity):
    model = build(heterogeneity)
    batch = batch_of(make_scene(4, num_agents=6))
    with torch.no_grad():
        plain, padded = model(batch), model(pad_with_garbage(batch, extra=17))
    torch.testing.assert_close(padded.location, plain.location, atol=1e-5, rtol=0)
    torch.testing.assert_close(padded.logits, plain.logits, atol=1e-5, rtol=0)


def test_batch_neighbours_change_nothing():
    model = build()
    scene = make_scene(4, num_agents=6)
    crowded = make_scene(5, num_agents=20, num_roads=8)  # more agents and lanes: more padding for `scene`
    with torch.no_grad():
        alone, together = model(batch_of(scene)), model(batch_of(scene, crowded))
    n = alone.location.shape[0]
    torch.testing.assert_close(together.location[:n], alone.location, atol=1e-5, rtol=0)
    torch.testing.assert_close(together.logits[:n], alone.logits, atol=1e-5, rtol=0)


def test_unobserved_agents_are_not_nodes():
    model = build()
    scene = make_scene(6, num_agents=7)
    assert not scene.agents.valid[-1, scene.current_step]  # the builder drops the last track early
    trimmed = scene.agents.subset(np.arange(len(scene.agents) - 1))
    with torch.no_grad():
        a = model(batch_of(scene))
        b = model(batch_of(dataclasses.replace(scene, agents=trimmed)))
    torch.testing.assert_close(a.location, b.location, atol=1e-5, rtol=0)


def test_map_free_scenes_work_without_nan():
    model = build()
    batch = batch_of(make_scene(7, with_map=False), make_scene(8, num_agents=1, with_map=False))
    assert batch.lane_valid.shape[1] == 0
    output = model(batch)
    assert torch.isfinite(output.location).all() and torch.isfinite(output.scale).all()
    output.location.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_typed_attention_is_eq1_and_eq2():
    """The source-space computation equals projecting every source to keys and values per type."""
    torch.manual_seed(0)
    m, s, dim, source_dim, types, heads = 5, 7, 16, 10, 3, 4
    attention = TypedAttention(dim, source_dim, types, heads)
    with torch.no_grad():
        attention.value_bias.normal_()
        attention.query_bias.normal_()
    centre, sources = torch.randn(m, dim), torch.randn(m, s, source_dim)
    membership = torch.rand(m, s, types) < 0.5
    membership[0] = False  # a centre with no source at all
    membership[1, :, 2] = False  # a type without sources
    aggregated = []
    for g in range(types):
        query = (centre @ attention.query_weight[g] + attention.query_bias[g]).view(m, heads, -1)
        key = (sources @ attention.key_weight[g]).view(m, s, heads, -1)
        value = (sources @ attention.value_weight[g] + attention.value_bias[g]).view(m, s, heads, -1)
        scores = torch.einsum("mhe,mshe->mhs", query, key) / (dim // heads) ** 0.5
        mask = membership[:, None, :, g]
        weights = torch.softmax(scores.masked_fill(~mask, -torch.inf), -1).nan_to_num(0.0)
        aggregated.append(torch.einsum("mhs,mshe->mhe", weights, value).reshape(m, dim))
    aggregated = torch.stack(aggregated, 1)
    present = membership.any(1)
    omega = torch.softmax(attention.type_score(aggregated).squeeze(-1).masked_fill(~present, -torch.inf), 1)
    expected = (omega.nan_to_num(0.0)[..., None] * aggregated).sum(1)
    torch.testing.assert_close(attention(centre, sources, membership), expected, atol=1e-5, rtol=1e-5)
    assert torch.all(attention(centre, sources, membership)[0] == 0)
