"""Speed of the Argoverse 1 map reader and of the drivable-area test it feeds (DAC, calibration).

A generated city in argoverse-api's file format: a raster of 1 m pixels with a road grid turned by 30°
(diagonal roads are the worst case for pixel rectangles) and lanes of 10 nodes scattered over it.
Figures (median of repeats after a warm-up, this one process):
- seconds to parse the city's files (done once per process);
- ms per sequence to cut out its local lanes and drivable area (`add_av1_map`);
- the drivable-area rectangles per sequence;
- ms per 1000 points of `points_in_drivable_area` beside the test of every edge it replaces, on the
  AV1 rectangles and on synthetic scenes' polygons; the two agree on every point (checked).

Run: `python -m benchmarks.bench_av1_map [--quick]`; prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.bench_dl import median_seconds
from hybrid.data.argoverse1_map import add_av1_map, city_map_for, read_city_map
from hybrid.data.config import SyntheticConfig
from hybrid.data.geometry import points_in_drivable_area
from hybrid.data.scene import DrivableArea, Scene
from hybrid.data.synthetic.generate import generate_scenes

CITY = "MIA"
ROAD_SPACING = 100.0  # m between parallel roads
ROAD_WIDTH = 12.0  # m
NODES_PER_LANE = 10


def write_city(directory: Path, size: int, num_lanes: int, seed: int = 0) -> None:
    """The three map files of a `size` m square city centred on the origin."""
    rng = np.random.default_rng(seed)
    rows, columns = np.mgrid[:size, :size]
    x, y = columns - size / 2, rows - size / 2  # city = image - size / 2
    angle = np.deg2rad(30.0)
    along, across = np.cos(angle) * x + np.sin(angle) * y, -np.sin(angle) * x + np.cos(angle) * y
    raster = ((along % ROAD_SPACING < ROAD_WIDTH) | (across % ROAD_SPACING < ROAD_WIDTH)).astype(np.uint8)
    city_to_image = np.eye(3)
    city_to_image[:2, 2] = size / 2
    np.save(directory / f"{CITY}_10316_driveable_area_mat_2019_05_28.npy", raster)
    np.save(directory / f"{CITY}_10316_npyimage_to_city_se2_2019_05_28.npy", city_to_image)

    starts = rng.uniform(-size / 2, size / 2, (num_lanes, 2))
    headings = rng.uniform(-np.pi, np.pi, num_lanes)
    steps = np.arange(NODES_PER_LANE)[None, :, None] * 3.0
    nodes = starts[:, None] + steps * np.stack([np.cos(headings), np.sin(headings)], axis=-1)[:, None]
    lines = ["<ArgoverseVectorMap>"]
    lines += [f'<node id="{i}" x="{x!r}" y="{y!r}" />' for i, (x, y) in enumerate(nodes.reshape(-1, 2).tolist())]
    for lane in range(num_lanes):
        successor = (lane + 1) % num_lanes
        lines += [
            f'<way lane_id="{lane}">',
            '<tag k="has_traffic_control" v="False" />',
            '<tag k="turn_direction" v="NONE" />',
            '<tag k="is_intersection" v="False" />',
            '<tag k="l_neighbor_id" v="None" />',
            '<tag k="r_neighbor_id" v="None" />',
            *(f'<nd ref="{lane * NODES_PER_LANE + i}" />' for i in range(NODES_PER_LANE)),
            f'<tag k="successor" v="{successor}" />',
            "</way>",
        ]
    lines.append("</ArgoverseVectorMap>")
    (directory / f"pruned_argoverse_{CITY}_10316_vector_map.xml").write_text("\n".join(lines))


def every_edge(points: np.ndarray, area: DrivableArea) -> np.ndarray:
    """The even-odd test over every edge of every polygon: what `points_in_drivable_area` computed before."""
    start = area.vertices.astype(np.float64)
    end = np.roll(start, -1, axis=1)
    x1, y1, x2, y2 = (a.reshape(-1) for a in (start[..., 0], start[..., 1], end[..., 0], end[..., 1]))
    dy = y2 - y1
    slope = np.divide(x2 - x1, dy, out=np.zeros_like(dy), where=dy != 0)
    inside = np.empty(len(points), bool)
    for lo in range(0, len(points), 4096):
        px, py = points[lo : lo + 4096, 0:1], points[lo : lo + 4096, 1:2]
        crossings = ((y1 > py) != (y2 > py)) & (px < x1 + (py - y1) * slope)
        inside[lo : lo + 4096] = (crossings.reshape(len(px), *start.shape[:2]).sum(axis=2) % 2).any(axis=1)
    return inside


def probe_points(scenes: list[Scene], per_scene: int, seed: int = 1) -> list[np.ndarray]:
    """Per scene, points scattered 30 m around its agents' tracks, where predictions land."""
    rng = np.random.default_rng(seed)
    points = []
    for scene in scenes:
        track = scene.agents.position[scene.agents.valid].astype(np.float64)
        points.append(track[rng.integers(0, len(track), per_scene)] + rng.uniform(-30, 30, (per_scene, 2)))
    return points


def area_test_figures(scenes: list[Scene], repeats: int, per_scene: int) -> dict[str, float]:
    points = probe_points(scenes, per_scene)
    agree = all(
        np.array_equal(points_in_drivable_area(p, s.drivable_area), every_edge(p, s.drivable_area))
        for s, p in zip(scenes, points, strict=True)
    )
    pairs = list(zip(scenes, points, strict=True))
    banded = median_seconds(lambda: [points_in_drivable_area(p, s.drivable_area) for s, p in pairs], repeats, warmup=1)
    reference = median_seconds(lambda: [every_edge(p, s.drivable_area) for s, p in pairs], repeats, warmup=1)
    per_1000 = 1000.0 / (len(scenes) * per_scene) * 1000.0
    return {
        "edges_per_scene": float(np.mean([s.drivable_area.vertices[..., 0].size for s in scenes])),
        "banded_ms_per_1000_points": banded * per_1000,
        "every_edge_ms_per_1000_points": reference * per_1000,
        "speedup": reference / banded,
        "identical": agree,
    }


def run(quick: bool = False) -> dict:
    size, num_lanes = (1200, 2000) if quick else (3000, 15000)
    repeats = 2 if quick else 5
    synthetic = generate_scenes(SyntheticConfig(), 20, 30, 0.1, seed=0, count=8 if quick else 40)
    sequences = [dataclasses.replace(scene, city=CITY) for scene in synthetic]  # tracks within ±250 m of the origin
    with tempfile.TemporaryDirectory() as directory:
        write_city(Path(directory), size, num_lanes)

        def parse() -> None:
            read_city_map.cache_clear()
            city_map_for(directory, CITY)

        parse_seconds = median_seconds(parse, repeats, warmup=1)
        attach_seconds = median_seconds(lambda: [add_av1_map(s, directory, 50.0) for s in sequences], repeats, warmup=1)
        mapped = [add_av1_map(s, directory, 50.0) for s in sequences]
    return {
        "city": {"size_m": size, "lanes": num_lanes, "parse_seconds": parse_seconds},
        "add_av1_map_ms_per_sequence": attach_seconds / len(sequences) * 1000.0,
        "rectangles_per_sequence": float(np.mean([len(s.drivable_area) for s in mapped])),
        "lanes_per_sequence": float(np.mean([len(s.lanes) for s in mapped])),
        "drivable_area_test": {
            "av1_rectangles": area_test_figures(mapped, repeats, 500 if quick else 3000),
            "synthetic_polygons": area_test_figures(synthetic, repeats, 500 if quick else 3000),
        },
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small city and fewer repeats")
    print(json.dumps(run(parser.parse_args().quick), indent=2))
