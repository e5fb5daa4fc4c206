import json
from dataclasses import fields

import numpy as np
import pytest

from hybrid.core.validation import ConfigError
from hybrid.data.config import SyntheticConfig
from hybrid.data.describe import describe, draw_scene_panel, main, panel_view
from hybrid.data.geometry import points_in_drivable_area
from hybrid.data.modality import focal_route_count, interaction_fraction, is_interactive, lane_change_targets
from hybrid.data.scene import NO_LANE, AgentType, Scene, TrafficLight
from hybrid.data.synthetic.generate import generate_scene, generate_scenes, scene_seed
from hybrid.data.synthetic.maps import FAMILIES, LANE_POINTS

DEFAULT = SyntheticConfig()
NOISE_FREE = SyntheticConfig(position_noise=0.0)


def _family(name: str, **overrides) -> SyntheticConfig:
    return SyntheticConfig(families={name: 1.0}, **overrides)


@pytest.fixture(scope="module")
def scenes_by_family() -> dict[str, list[Scene]]:
    return {family: generate_scenes(_family(family, position_noise=0.0), 20, 30, 0.1, 7, 8) for family in FAMILIES}


@pytest.fixture(scope="module")
def default_scenes() -> list[Scene]:
    return generate_scenes(DEFAULT, 20, 30, 0.1, 0, 200)


def _arrays(scene: Scene) -> dict[str, np.ndarray]:
    out = {f"agents.{f.name}": getattr(scene.agents, f.name) for f in fields(scene.agents)}
    out.update({f"lanes.{f.name}": getattr(scene.lanes, f.name) for f in fields(scene.lanes)})
    out["area.vertices"] = scene.drivable_area.vertices
    out["area.num_vertices"] = scene.drivable_area.num_vertices
    return out


def test_same_seed_gives_identical_bytes_and_other_seeds_differ():
    first = _arrays(generate_scene(DEFAULT, 20, 30, 0.1, seed=123))
    again = _arrays(generate_scene(DEFAULT, 20, 30, 0.1, seed=123))
    for name, array in first.items():
        assert array.dtype == again[name].dtype and array.tobytes() == again[name].tobytes(), name
    other = _arrays(generate_scene(DEFAULT, 20, 30, 0.1, seed=124))
    assert first["agents.position"].shape != other["agents.position"].shape or not np.array_equal(
        first["agents.position"], other["agents.position"]
    )


def test_generate_scenes_matches_single_scene_generation_whatever_the_batch():
    scenes = generate_scenes(DEFAULT, 20, 30, 0.1, seed=5, count=40, progress=False)
    assert len({s.scene_id for s in scenes}) == 40
    for index in (0, 17, 39):
        alone = _arrays(generate_scene(DEFAULT, 20, 30, 0.1, scene_seed(5, index)))
        batched = _arrays(scenes[index])
        for name, array in alone.items():
            assert array.tobytes() == batched[name].tobytes(), (index, name)
    assert generate_scenes(DEFAULT, 20, 30, 0.1, seed=5, count=3)[2].scene_id == scenes[2].scene_id


def test_every_family_yields_a_valid_lane_graph(scenes_by_family):
    for family, scenes in scenes_by_family.items():
        for scene in scenes:
            lanes = scene.lanes
            count = len(lanes)
            assert scene.city == family and scene.source == "synthetic"
            assert lanes.centerline.shape == (count, LANE_POINTS, 2)
            for links in (lanes.successors, lanes.predecessors):
                assert ((links == NO_LANE) | ((links >= 0) & (links < count))).all()
            successor_pairs = {(i, int(j)) for i in range(count) for j in lanes.successors[i] if j != NO_LANE}
            predecessor_pairs = {(int(j), i) for i in range(count) for j in lanes.predecessors[i] if j != NO_LANE}
            assert successor_pairs == predecessor_pairs, family
            for i, j in successor_pairs:
                gap = np.linalg.norm(lanes.centerline[i, -1] - lanes.centerline[j, 0])
                assert gap < 0.5, (family, i, j, gap)
                end, start = np.diff(lanes.centerline[i, -2:], axis=0)[0], np.diff(lanes.centerline[j, :2], axis=0)[0]
                turn = np.angle(np.exp(1j * (np.arctan2(start[1], start[0]) - np.arctan2(end[1], end[0]))))
                assert abs(turn) < 0.35, (family, i, j, turn)
            segment = np.diff(lanes.centerline, axis=1)
            heading = np.arctan2(segment[..., 1], segment[..., 0])
            assert (np.abs(np.angle(np.exp(1j * np.diff(heading, axis=1)))) < 0.5).all(), family
            for i in range(count):
                if lanes.right_neighbor[i] != NO_LANE:
                    assert lanes.left_neighbor[lanes.right_neighbor[i]] == i


def test_boundaries_lie_at_half_width_across_the_centerline(scenes_by_family):
    for scenes in scenes_by_family.values():
        lanes = scenes[0].lanes
        left = lanes.left_boundary - lanes.centerline
        right = lanes.right_boundary - lanes.centerline
        np.testing.assert_allclose(left, -right, atol=1e-4)
        half = np.linalg.norm(left, axis=-1)
        assert np.ptp(half, axis=1).max() < 1e-3 and ((half > 1.4) & (half < 2.0)).all()  # widths 3.0–3.8 m
        tangent = np.gradient(lanes.centerline.astype(np.float64), axis=1)
        tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
        assert np.abs((tangent * left).sum(-1)).max() < 0.02 * half.max()
        cross = tangent[..., 0] * left[..., 1] - tangent[..., 1] * left[..., 0]
        assert (cross > 0).all()  # the left boundary is on the left of the direction of travel


def test_agents_never_start_in_collision_and_counts_follow_config(scenes_by_family, default_scenes):
    for scene in [s for scenes in scenes_by_family.values() for s in scenes] + default_scenes[:50]:
        agents = scene.agents
        start = agents.position[agents.valid[:, 0], 0]
        distance = np.linalg.norm(start[:, None] - start[None], axis=-1)
        np.fill_diagonal(distance, np.inf)
        assert distance.min() > 4.5, scene.scene_id
        assert DEFAULT.min_agents <= len(agents) <= DEFAULT.max_agents
        assert (agents.type == AgentType.VEHICLE).mean() > 0.5


def test_conflicting_lanes_are_never_green_together(scenes_by_family):
    for scene in scenes_by_family["intersection"]:
        lanes = scene.lanes
        light = lanes.traffic_light
        signalised = np.flatnonzero((light != TrafficLight.NONE).any(1))
        assert lanes.is_intersection[signalised].all() and len(signalised) >= 4
        conflicts = _conflicting(lanes, signalised)
        assert conflicts, "an intersection without a single conflict is not a test"
        for i, j in conflicts:
            both_green = (light[i] == TrafficLight.GREEN) & (light[j] == TrafficLight.GREEN)
            assert not both_green.any(), (scene.scene_id, i, j)
        # green never turns straight to red: a yellow comes in between
        changes = light[signalised, :-1], light[signalised, 1:]
        assert not ((changes[0] == TrafficLight.GREEN) & (changes[1] == TrafficLight.RED)).any()
    long = generate_scene(_family("intersection"), 20, 600, 0.1, seed=3).lanes.traffic_light
    assert ((long == TrafficLight.GREEN).any(1) == (long != TrafficLight.NONE).any(1)).all()


def _conflicting(lanes, candidates) -> list[tuple[int, int]]:
    """Lane pairs whose centerlines cross (not at a shared start) or that merge into one successor."""
    pairs = []
    for a, i in enumerate(candidates):
        for j in candidates[a + 1 :]:
            merge = set(lanes.successors[i][lanes.successors[i] >= 0]) & set(
                lanes.successors[j][lanes.successors[j] >= 0]
            )
            shared_start = np.linalg.norm(lanes.centerline[i, 0] - lanes.centerline[j, 0]) < 0.5
            if merge or _polylines_cross(lanes.centerline[i], lanes.centerline[j], skip_start=shared_start):
                pairs.append((int(i), int(j)))
    return pairs


def _polylines_cross(a: np.ndarray, b: np.ndarray, skip_start: bool) -> bool:
    for k in range(len(a) - 1):
        for m in range(len(b) - 1):
            if skip_start and k == 0 and m == 0:
                continue
            p, r, q, s = a[k], a[k + 1] - a[k], b[m], b[m + 1] - b[m]
            denom = r[0] * s[1] - r[1] * s[0]
            if denom == 0:
                continue
            t = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / denom
            u = ((q - p)[0] * r[1] - (q - p)[1] * r[0]) / denom
            if 0 <= t <= 1 and 0 <= u <= 1:
                return True
    return False


def test_focal_agent_is_unique_valid_throughout_and_scored(default_scenes):
    for scene in default_scenes:
        agents = scene.agents
        assert agents.focal.sum() == 1
        focal = int(np.flatnonzero(agents.focal)[0])
        assert agents.valid[focal].all() and agents.scored[focal]
        np.testing.assert_array_equal(agents.scored, agents.valid[:, scene.num_observed :].all(1))
        assert scene.metadata["interactive"] == is_interactive(scene)


def test_tracks_are_kinematically_consistent_and_stay_on_the_road(scenes_by_family):
    inside, total = 0, 0
    for scenes in scenes_by_family.values():
        for scene in scenes:
            agents = scene.agents
            speed = np.linalg.norm(agents.velocity, axis=-1)
            direction = np.stack([np.cos(agents.heading), np.sin(agents.heading)], axis=-1)
            np.testing.assert_allclose(agents.velocity, speed[..., None] * direction, atol=1e-3)
            both = agents.valid[:, 1:] & agents.valid[:, :-1]
            step = np.diff(agents.position, axis=1)
            np.testing.assert_allclose(step[both], (agents.velocity[:, :-1] * scene.dt)[both], atol=2e-3)
            assert speed.max() < 40.0
            points = agents.position[agents.valid]
            inside += int(points_in_drivable_area(points, scene.drivable_area).sum())
            total += len(points)
    assert inside / total > 0.99


def test_dropout_leaves_the_focal_track_whole():
    always = generate_scenes(SyntheticConfig(dropout_probability=1.0), 20, 30, 0.1, 1, 10)
    never = generate_scenes(SyntheticConfig(dropout_probability=0.0), 20, 30, 0.1, 1, 10)
    for scene in always:
        others = ~scene.agents.focal
        assert not scene.agents.valid[others].all(1).any()
        assert scene.agents.valid[scene.agents.focal].all()
    assert all(s.agents.valid[:, 0].all() for s in never)  # without dropout nobody appears late


def test_long_horizon_and_interaction_fraction(default_scenes):
    long = generate_scenes(DEFAULT, 50, 60, 0.1, 2, 6)
    assert all(s.num_steps == 110 and s.agents.valid[s.agents.focal].all() for s in long)
    assert interaction_fraction(default_scenes) >= 0.2
    with pytest.raises(ValueError, match="at least one scene"):
        interaction_fraction([])


def test_focal_futures_are_multimodal_and_reach_real_branches(default_scenes):
    routes = np.array([focal_route_count(s) for s in default_scenes])
    branches = np.array([focal_route_count(s, lane_changes=False) for s in default_scenes])
    assert (routes > 1).mean() >= 0.3
    assert (branches > 1).mean() >= 0.2  # a choice in the lane graph, not only a lane change
    assert (branches <= routes).all()
    junctions = [s for s in default_scenes if s.city in ("intersection", "t_junction")]
    assert np.mean([focal_route_count(s, lane_changes=False) > 1 for s in junctions]) >= 0.3


def test_lane_changes_count_only_where_the_neighbour_runs_on(scenes_by_family):
    for scene in scenes_by_family["straight"]:
        targets = lane_change_targets(scene.lanes)
        has_neighbour = np.stack([scene.lanes.left_neighbor, scene.lanes.right_neighbor], 1) != NO_LANE
        np.testing.assert_array_equal(targets != NO_LANE, has_neighbour)  # a plain road: every neighbour counts
    for scene in scenes_by_family["intersection"] + scenes_by_family["merge"]:
        lanes = scene.lanes
        targets = lane_change_targets(lanes)
        feeds_junction = np.array([lanes.is_intersection[row[row >= 0]].any() for row in lanes.successors])
        assert (targets[feeds_junction | lanes.is_intersection] == NO_LANE).all(), scene.scene_id
    for scene in scenes_by_family["merge"]:
        lanes = scene.lanes
        targets = lane_change_targets(lanes)
        merged_into = int(np.flatnonzero((lanes.predecessors >= 0).sum(1) > 1)[0])
        taper = [int(p) for p in lanes.predecessors[merged_into] if p >= 0 and lanes.left_neighbor[p] == NO_LANE]
        accel = [int(p) for p in lanes.predecessors[taper[0]] if p >= 0]
        assert len(taper) == 1 and (targets[taper + accel] == NO_LANE).all(), scene.scene_id  # the on-ramp
        assert targets[lanes.left_neighbor[accel[0]], 1] == NO_LANE  # nor from the main lane into it
        diverging = [row[row >= 0] for row in lanes.successors if (row >= 0).sum() > 1]
        assert len(diverging) == 1 and len(diverging[0]) == 2, scene.scene_id  # the off-ramp


def test_panel_view_frames_the_junction_and_the_focal_agent(scenes_by_family):
    for family in ("intersection", "t_junction", "merge", "straight"):
        for scene in scenes_by_family[family][:3]:
            center, half = panel_view(scene)
            focal = scene.agents.focal
            shown = [
                scene.agents.position[focal, scene.current_step],
                scene.lanes.centerline[scene.lanes.is_intersection].reshape(-1, 2),
                scene.lanes.centerline[(scene.lanes.predecessors >= 0).sum(1) > 1, 0],  # merge nodes
            ]
            assert (np.abs(np.concatenate(shown) - center) <= half + 1e-6).all(), (family, scene.scene_id)
            extent = np.ptp(scene.lanes.centerline.reshape(-1, 2), axis=0).max()
            assert half <= 0.5 * extent + 15.0


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match=r"data\.synthetic\.families.*roundabout"):
        SyntheticConfig(families={"roundabout": 1.0})
    with pytest.raises(ConfigError, match=r"data\.synthetic\.families\.merge"):
        SyntheticConfig(families={"merge": -1.0, "straight": 1.0})
    with pytest.raises(ConfigError, match=r"data\.synthetic\.max_agents"):
        SyntheticConfig(min_agents=10, max_agents=5)
    with pytest.raises(ValueError, match="num_observed"):
        generate_scene(DEFAULT, 1, 30, 0.1, 0)


def test_describe_card_and_panel(tmp_path, default_scenes):
    card = describe(default_scenes[:60])
    assert set(card) >= {"all"} and card["all"]["scenes"] == 60
    assert sum(row["scenes"] for key, row in card.items() if key != "all") == 60
    row = card["all"]
    assert 0.0 <= row["branch_share"] <= row["multimodal_share"] <= 1.0 and row["speed_mps"]["p50"] > 1.0
    assert card.get("intersection", {"multimodal_share": 1.0})["multimodal_share"] > 0.0
    draw_scene_panel(default_scenes[:6], tmp_path / "panel.png")
    assert (tmp_path / "panel.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    main(["--count", "12", "--seed", "1", "--out", str(tmp_path / "card")])
    saved = json.loads((tmp_path / "card" / "card.json").read_text())
    assert saved["all"]["scenes"] == 12 and (tmp_path / "card" / "card.md").exists()
    assert not list((tmp_path / "card").glob(".*tmp"))
