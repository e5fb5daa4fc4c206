import dataclasses

import numpy as np
import torch
from dl_scenes import make_scene, transform_scene

from hybrid.data.dataset import make_loader
from hybrid.data.features import LANE_ATTRIBUTES, collate, featurise
from hybrid.data.scene import prediction_targets


def test_agents_are_the_prediction_targets_in_their_own_frame():
    scene = make_scene(0, num_agents=8)
    features = featurise(scene)
    targets = prediction_targets(scene)
    np.testing.assert_array_equal(features.agent_index, targets)
    assert features.history.shape == (len(targets), scene.num_observed, 2)
    assert features.future.shape == (len(targets), scene.num_future, 2)
    # agents drive straight along their lane: in their own frame the future lies along +x
    moving = np.linalg.norm(features.future[:, -1], axis=-1) > 5.0
    assert moving.any()
    final = features.future[moving, -1]
    assert np.all(final[:, 0] > 0) and np.all(np.abs(final[:, 1]) < 0.5)
    assert not features.history_valid[:, 0].any()  # no displacement before the first step


def test_local_graph_respects_radius_and_caps():
    scene = make_scene(1, num_agents=12, num_roads=6)
    features = featurise(scene, local_radius=20.0, max_agent_neighbors=4, max_lane_neighbors=10)
    assert features.agent_neighbors.shape[1] <= 4 and features.lane_valid.shape[1] <= 10
    valid = features.agent_neighbors >= 0
    assert np.all(np.linalg.norm(features.agent_edge[..., :2], axis=-1)[valid] <= 20.0 + 1e-4)
    assert np.all(np.linalg.norm(features.lane_edge[..., :2], axis=-1)[features.lane_valid] <= 20.0 + 1e-4)
    rows = np.arange(features.num_agents)[:, None]
    assert not np.any((features.agent_neighbors == rows) & valid)  # no self loops
    assert features.lane_attr.shape[-1] == LANE_ATTRIBUTES


def test_local_graph_keeps_exactly_the_nearest_neighbours_within_the_radius():
    scene = make_scene(1, num_agents=12, num_roads=6)
    radius, agent_cap, lane_cap = 30.0, 4, 10
    features = featurise(scene, local_radius=radius, max_agent_neighbors=agent_cap, max_lane_neighbors=lane_cap)
    targets = prediction_targets(scene)
    origin = scene.agents.position[targets, scene.current_step].astype(np.float64)
    heading = scene.agents.heading[targets, scene.current_step].astype(np.float64)
    midpoints = (scene.lanes.centerline[:, 1:] + scene.lanes.centerline[:, :-1]).reshape(-1, 2) / 2
    capped_agents = capped_lanes = 0
    for i in range(len(targets)):
        distance = np.linalg.norm(origin - origin[i], axis=-1)
        others = [j for j in np.argsort(distance) if j != i and distance[j] <= radius]
        kept = features.agent_neighbors[i][features.agent_neighbors[i] >= 0]
        assert sorted(kept.tolist()) == sorted(others[:agent_cap]), i
        # each neighbour's pose in the centre's frame: rotate the world offset by minus the centre's heading
        for slot in np.flatnonzero(features.agent_neighbors[i] >= 0):
            j = features.agent_neighbors[i, slot]
            dx, dy = origin[j] - origin[i]
            c, s = np.cos(heading[i]), np.sin(heading[i])
            relative = [
                c * dx + s * dy,
                -s * dx + c * dy,
                np.cos(heading[j] - heading[i]),
                np.sin(heading[j] - heading[i]),
            ]
            np.testing.assert_allclose(features.agent_edge[i, slot], relative, atol=1e-4)
        capped_agents += len(others) > agent_cap
        lane_distance = np.sort(np.linalg.norm(midpoints - origin[i], axis=-1))
        nearest_lanes = lane_distance[lane_distance <= radius][:lane_cap]
        kept_lanes = np.linalg.norm(features.lane_edge[i, features.lane_valid[i], :2], axis=-1)
        np.testing.assert_allclose(np.sort(kept_lanes), nearest_lanes, atol=1e-4, err_msg=str(i))
        capped_lanes += (lane_distance <= radius).sum() > lane_cap
    # the scene makes both caps bind for some centres and not for others
    assert 0 < capped_agents < len(targets) and capped_lanes > 0


def test_features_do_not_depend_on_the_world_frame():
    scene = make_scene(2)
    moved = transform_scene(scene, angle=2.1, translation=(350.0, -120.0))
    a, b = featurise(scene), featurise(moved)
    for name in ("history", "future", "agent_edge", "lane_vector", "lane_edge", "global_edge"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=2e-4, err_msg=name)


def test_map_free_scene_has_no_lane_nodes():
    features = featurise(make_scene(3, with_map=False))
    assert features.lane_valid.shape == (features.num_agents, 0)
    assert features.lane_edge.shape == (features.num_agents, 0, 4)


def test_collate_offsets_neighbours_into_the_flat_batch():
    scenes = [make_scene(4, num_agents=5), make_scene(5, num_agents=9, with_map=False)]
    items = [(i, featurise(s)) for i, s in enumerate(scenes)]
    batch = collate(items)
    counts = [f.num_agents for _, f in items]
    assert batch.num_agents == sum(counts)
    second = slice(counts[0], None)
    picked = batch.agent_neighbors[second][batch.agent_neighbor_valid[second]]
    assert torch.all(picked >= counts[0])  # neighbours stay inside their own scene
    assert torch.equal(batch.scene_index, torch.repeat_interleave(torch.tensor([0, 1]), torch.tensor(counts)))
    own = batch.scene_agents[torch.arange(counts[0]), torch.arange(counts[0])]
    assert torch.equal(own, torch.arange(counts[0]))
    assert not batch.scene_agent_valid[torch.arange(counts[0]), torch.arange(counts[0])].any()


def test_loader_yields_every_scene_once():
    scenes = [make_scene(s, num_agents=4) for s in range(7)]
    loader = make_loader(scenes, batch_size=3, shuffle=True, num_workers=0, seed=0)
    seen = torch.cat([torch.unique(batch.scene_index) for batch in loader])
    assert sorted(seen.tolist()) == list(range(7))


def test_cached_local_graphs_equal_the_per_step_ones():
    scenes = [make_scene(s, num_agents=3 + s % 5, num_roads=2 + s % 3, with_map=s != 4) for s in range(9)]
    graph = {"local_radius": 30.0, "max_agent_neighbors": 3, "max_lane_neighbors": 12}
    per_step = make_loader(scenes, batch_size=4, shuffle=True, num_workers=1, seed=5, **graph)
    cached = make_loader(scenes, batch_size=4, shuffle=True, num_workers=1, seed=5, cache_graphs=True, **graph)
    assert per_step.dataset.features is None and len(cached.dataset.features) == len(scenes)
    for _ in range(2):  # two epochs: the cache serves the same batches in the same order
        batches = list(zip(per_step, cached, strict=True))
        assert len(batches) == 3
        for fresh, stored in batches:
            assert fresh.scene_ids == stored.scene_ids
            for field in dataclasses.fields(fresh):
                value = getattr(fresh, field.name)
                if isinstance(value, torch.Tensor):
                    assert value.dtype == getattr(stored, field.name).dtype, field.name
                    assert torch.equal(value, getattr(stored, field.name)), field.name
    over_budget = make_loader(
        scenes, batch_size=4, shuffle=False, num_workers=0, seed=5, cache_graphs=True, cache_budget_mib=1e-3, **graph
    )
    assert over_budget.dataset.features is None  # featurised per step instead
