"""Argoverse 1 map files written in argoverse-api's released format, for the map reader's tests.

`write_city_map` writes the three files of one city (vector-map XML, drivable-area raster, SE(2)
transform) exactly as `map_files/` holds them; `write_maps_following_tracks` builds such maps for real
AV1 sequences: a chain of lanes along each AGENT's whole path and a raster that is drivable around
every track.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

CITY_IDS = {"MIA": 10316, "PIT": 10314}  # argoverse-api's map_api.py
DATE = "2019_05_28"


@dataclasses.dataclass
class MapLane:
    lane_id: int
    centerline: np.ndarray  # [n, 2] city frame, in the direction of travel
    turn_direction: str = "NONE"
    is_intersection: bool = False
    has_traffic_control: bool = False
    l_neighbor_id: int | None = None
    r_neighbor_id: int | None = None
    predecessors: tuple[int, ...] = ()
    successors: tuple[int, ...] = ()


def vector_map_xml(lanes: list[MapLane]) -> str:
    """The XML of argoverse-api's `pruned_argoverse_*_vector_map.xml`: nodes first, then one way per lane."""
    root = ET.Element("ArgoverseVectorMap")
    node_ids = []
    for lane in lanes:
        ids = []
        for x, y in lane.centerline:
            ids.append(len(ids) + sum(map(len, node_ids)))
            ET.SubElement(root, "node", id=str(ids[-1]), x=repr(float(x)), y=repr(float(y)))
        node_ids.append(ids)
    for lane, ids in zip(lanes, node_ids, strict=True):
        way = ET.SubElement(root, "way", lane_id=str(lane.lane_id))
        for key, value in (
            ("has_traffic_control", lane.has_traffic_control),
            ("turn_direction", lane.turn_direction),
            ("is_intersection", lane.is_intersection),
            ("l_neighbor_id", lane.l_neighbor_id),
            ("r_neighbor_id", lane.r_neighbor_id),
        ):
            ET.SubElement(way, "tag", k=key, v=str(value))
        for node_id in ids:
            ET.SubElement(way, "nd", ref=str(node_id))
        for key, links in (("predecessor", lane.predecessors), ("successor", lane.successors)):
            for link in links:
                ET.SubElement(way, "tag", k=key, v=str(link))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def write_city_map(
    directory: Path, city: str, lanes: list[MapLane], raster: np.ndarray, city_to_image: np.ndarray
) -> tuple[Path, Path, Path]:
    """Write the vector map, the raster and its `npyimage_to_city_se2` matrix; returns their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    prefix = f"{city}_{CITY_IDS[city]}"
    xml_path = directory / f"pruned_argoverse_{prefix}_vector_map.xml"
    xml_path.write_text(vector_map_xml(lanes))
    raster_path = directory / f"{prefix}_driveable_area_mat_{DATE}.npy"
    np.save(raster_path, raster)
    transform_path = directory / f"{prefix}_npyimage_to_city_se2_{DATE}.npy"
    np.save(transform_path, city_to_image)
    return xml_path, raster_path, transform_path


def translation(tx: float, ty: float, quarter_turns: int = 0) -> np.ndarray:
    """A city → image SE(2) matrix: a rotation by `quarter_turns` x 90°, then a translation."""
    angle = quarter_turns * np.pi / 2
    matrix = np.eye(3)
    matrix[:2, :2] = np.round([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    matrix[:2, 2] = tx, ty
    return matrix


def argoverse_lookup(points: np.ndarray, raster: np.ndarray, city_to_image: np.ndarray) -> np.ndarray:
    """argoverse-api's `get_raster_layer_points_boolean` for the drivable area, as its source reads."""
    city = np.round(points).astype(np.int64)
    image = (city @ city_to_image[:2, :2].T + city_to_image[:2, 2]).astype(np.int64)
    inside = (image[:, 1] > 0) & (image[:, 1] < raster.shape[0]) & (image[:, 0] > 0) & (image[:, 0] < raster.shape[1])
    values = np.zeros(len(points))
    values[inside] = raster[image[inside, 1], image[inside, 0]]
    return values == 1.0


def write_maps_following_tracks(csv_paths: list[Path], directory: Path, corridor: float = 4.0) -> None:
    """Per city of `csv_paths`: lanes along each AGENT's smoothed path, drivable within `corridor` m of any track.

    Each AGENT path becomes a chain of three lanes linked by successors; the raster (1 m pixels,
    a whole-metre translation) covers every track with a 60 m margin.
    """
    by_city: dict[str, list[pd.DataFrame]] = {}
    for path in csv_paths:
        frame = pd.read_csv(path)
        by_city.setdefault(str(frame.CITY_NAME.iloc[0]), []).append(frame)
    for city, frames in by_city.items():
        lanes: list[MapLane] = []
        tracks = []
        for number, frame in enumerate(frames):
            agent = frame[frame.OBJECT_TYPE == "AGENT"].sort_values("TIMESTAMP")[["X", "Y"]].to_numpy()
            kernel = np.ones(5) / 5  # the tracker's jitter would make a zig-zag lane
            smooth = np.stack([np.convolve(np.pad(c, 2, mode="edge"), kernel, "valid") for c in agent.T], axis=1)
            ahead = smooth[-1] + 30.0 * _unit(smooth[-1] - smooth[-6])  # room to drive on past the last step
            behind = smooth[0] - 30.0 * _unit(smooth[5] - smooth[0])
            path = np.concatenate([behind[None], smooth[::2], ahead[None]])
            pieces = np.array_split(np.arange(len(path)), 3)
            ids = [1000 * (number + 1) + i for i in range(3)]
            for i, piece in enumerate(pieces):
                stop = min(piece[-1] + 2, len(path))  # consecutive lanes share their joint
                lanes.append(
                    MapLane(
                        ids[i],
                        path[piece[0] : stop],
                        predecessors=tuple(ids[i - 1 : i]),
                        successors=tuple(ids[i + 1 : i + 2]),
                    )
                )
            for _, track in frame.groupby("TRACK_ID"):
                tracks.append(track[["X", "Y"]].to_numpy())
            tracks.append(path)
        points = np.concatenate(tracks)
        low = np.floor(points.min(axis=0)) - 60
        high = np.ceil(points.max(axis=0)) + 60
        shape = (int(high[1] - low[1]) + 1, int(high[0] - low[0]) + 1)  # rows: y, columns: x
        raster = np.zeros(shape, np.uint8)
        for column, row in np.rint(points - low).astype(int):
            reach = int(corridor)
            raster[max(row - reach, 0) : row + reach + 1, max(column - reach, 0) : column + reach + 1] = 1
        write_city_map(directory, city, lanes, raster, translation(-low[0], -low[1]))


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / max(float(np.linalg.norm(vector)), 1e-9)
