"""Argoverse 1 HD maps (argoverse-api's released `map_files/`) → the lanes and drivable area of a `Scene`.

The files of one city (MIA, PIT), as argoverse-api's `ArgoverseMap` and `vector_map_loader` read them:

- `pruned_argoverse_{CITY}_{ID}_vector_map.xml`: `<node id x y [height]>` elements and `<way lane_id>`
  elements, one per lane segment. A way lists its centerline nodes (`<nd ref>`) in the direction of travel
  and its attributes as `<tag k v>`: `has_traffic_control` and `is_intersection` ("True"/"False"),
  `turn_direction` ("NONE"/"LEFT"/"RIGHT"), `l_neighbor_id` and `r_neighbor_id` (a lane id or "None"),
  and any number of `predecessor` and `successor` tags.
- `{CITY}_{ID}_driveable_area_mat_{DATE}.npy`: a 2-D raster at 1 m per pixel, 1 where drivable.
- `{CITY}_{ID}_npyimage_to_city_se2_{DATE}.npy`: a 3 x 3 SE(2) matrix. Despite its name argoverse-api
  applies it to city coordinates: `get_raster_layer_points_boolean` rounds a city point, transforms it to
  image coordinates (u = column, v = row), truncates them and reads `raster[v, u]`; row 0 and column 0
  read as not drivable.

A city's files are parsed once per process (`read_city_map` is cached by path, size and mtime). Per
sequence, the lanes are those whose centerline box, padded by half the lane width, overlaps the square of
half-side `radius` around any agent observed at the current step: the query HiVT's preprocessing makes
through argoverse-api's `get_lane_ids_in_xy_bbox`. They are resampled like the AV2 loader's lanes, with
boundaries hallucinated at ±1.9 m (argoverse-api's 3.8 m average lane width). AV1 has no signal states,
so `traffic_light` is NONE; the lanes' `has_traffic_control` flags and lane ids go to the scene metadata.

The drivable area is the raster inside the box of every track's valid positions grown by `radius`, turned
into exact polygons: each run of drivable pixels in a row becomes a rectangle, and runs repeating in the
following rows are merged into one. A pixel covers the unit square around its image coordinates, so for
a transform with a rotation by a multiple of 90° and a whole-metre translation the polygons hold exactly
the points argoverse-api's lookup calls drivable (otherwise they are its continuous version).
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hybrid.core.hashing import FileDigests
from hybrid.data.errors import DataError
from hybrid.data.geometry import NUM_LANE_POINTS, resample_polylines
from hybrid.data.scene import NO_LANE, DrivableArea, Lanes, Scene, TurnDirection

HALF_LANE_WIDTH = 1.9  # m, half of argoverse-api's average lane width (centerline_to_polygon)
TURN_DIRECTIONS = {"NONE": TurnDirection.STRAIGHT, "LEFT": TurnDirection.LEFT, "RIGHT": TurnDirection.RIGHT}
BOOLEANS = {"True": True, "False": False}
REQUIRED_TAGS = ("has_traffic_control", "turn_direction", "is_intersection", "l_neighbor_id", "r_neighbor_id")
# the released map files, per city: every one of them is part of the data cache key
MAP_FILE_PATTERNS = (
    "pruned_argoverse_{city}_*_vector_map.xml",
    "{city}_*_driveable_area_mat_*.npy",
    "{city}_*_npyimage_to_city_se2_*.npy",
)


@dataclasses.dataclass(frozen=True)
class CityMap:
    """One city's vector map and drivable-area raster; link and neighbour arrays hold indices into it."""

    files: tuple[Path, Path, Path]  # vector map, raster, transform
    lane_ids: np.ndarray  # [N] int64
    centerlines: list[np.ndarray]  # N arrays [n_i >= 2, 2] float64, city frame
    bounds: np.ndarray  # [N, 4] float64: min x, min y, max x, max y of each centerline
    turn_direction: np.ndarray  # [N] int8, TurnDirection
    is_intersection: np.ndarray  # [N] bool
    has_traffic_control: np.ndarray  # [N] bool
    left_neighbor: np.ndarray  # [N] int64, -1 when absent (or pruned from the map)
    right_neighbor: np.ndarray  # [N] int64
    predecessors: list[list[int]]
    successors: list[list[int]]
    raster: np.ndarray  # [H, W], memory-mapped
    city_to_image: np.ndarray  # [3, 3] float64, the `npyimage_to_city_se2` matrix

    @property
    def raster_path(self) -> Path:
        return self.files[1]


def add_av1_map(scene: Scene, map_root: str | Path, radius: float) -> Scene:
    """`scene` (map-free, from `load_av1_csv`) with the local lanes and drivable area of its city's map."""
    city_map = city_map_for(map_root, scene.city)
    lanes, chosen = local_lanes(city_map, scene, radius)
    return dataclasses.replace(
        scene,
        lanes=lanes,
        drivable_area=local_drivable_area(city_map, scene, radius),
        metadata={
            **scene.metadata,
            "map_files": [str(path) for path in city_map.files],
            "lane_ids": city_map.lane_ids[chosen].tolist(),
            "lane_has_traffic_control": city_map.has_traffic_control[chosen].tolist(),
        },
    )


def city_map_for(map_root: str | Path, city: str) -> CityMap:
    """The parsed map of `city` under `map_root`; DataError naming the file when one is missing or bad."""
    files = city_files(Path(map_root), city)
    return read_city_map(*((str(path.resolve()), *_stat(path)) for path in files))


def city_files(map_root: Path, city: str) -> tuple[Path, Path, Path]:
    """The vector map, raster and transform of `city`: one file each, the raster pair of the map's city id."""
    vector_map = _only_file(map_root, f"pruned_argoverse_{city}_*_vector_map.xml")
    city_id = vector_map.name.removeprefix(f"pruned_argoverse_{city}_").removesuffix("_vector_map.xml")
    raster = _only_file(map_root, f"{city}_{city_id}_driveable_area_mat_*.npy")
    transform = _only_file(map_root, f"{city}_{city_id}_npyimage_to_city_se2_*.npy")
    return vector_map, raster, transform


def map_fingerprint(map_root: str | Path, digests: FileDigests) -> list[list]:
    """[name, size, sha256] of every released map file under `map_root`, for the data cache key; `digests`
    reads a file again only when its size or mtime changed (the rasters are large)."""
    root = Path(map_root)
    paths = sorted({path for pattern in MAP_FILE_PATTERNS for path in root.glob(pattern.format(city="*"))})
    return [[path.name, path.stat().st_size, digests.digest(path)] for path in paths]


def _only_file(directory: Path, pattern: str) -> Path:
    matches = sorted(directory.glob(pattern))
    if len(matches) != 1:
        found = "none" if not matches else [m.name for m in matches]
        detail = f"expected one map file matching {pattern!r}, found {found}"
        raise DataError(directory / pattern, "missing_file", detail)
    return matches[0]


def _stat(path: Path) -> tuple[int, int]:
    status = path.stat()
    return status.st_size, status.st_mtime_ns


@functools.lru_cache(maxsize=8)
def read_city_map(*files: tuple[str, int, int]) -> CityMap:
    """Parse the (vector map, raster, transform) files; size and mtime in the key make an edited file reread."""
    vector_map, raster_path, transform_path = (Path(name) for name, _, _ in files)
    lanes = _read_vector_map(vector_map)
    raster, city_to_image = _read_raster(raster_path, transform_path)
    return CityMap(files=(vector_map, raster_path, transform_path), raster=raster, city_to_image=city_to_image, **lanes)


def _read_vector_map(path: Path) -> dict:
    """The lane fields of `CityMap` from the XML, with every attribute checked as argoverse-api reads it."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise DataError(path, "unreadable", f"malformed XML ({error})") from None
    except OSError as error:
        raise DataError(path, "unreadable", f"cannot read the vector map ({error})") from None

    nodes: dict[int, tuple[float, float]] = {}
    ways = []
    for position, element in enumerate(root):
        if element.tag == "node":
            node_id = _integer(path, element.get("id"), f"<node> #{position} attribute 'id'")
            where = f"<node id={node_id}>"
            xy = tuple(_number(path, element.get(axis), f"{where} attribute {axis!r}") for axis in ("x", "y"))
            nodes[node_id] = xy
        elif element.tag == "way":
            ways.append(element)
        else:
            raise DataError(path, "bad_field", f"unknown element <{element.tag}> (expected <node> or <way>)")

    index_of: dict[int, int] = {}
    parsed = []
    for way in ways:
        lane_id = _integer(path, way.get("lane_id"), "<way> attribute 'lane_id'")
        if lane_id in index_of:
            raise DataError(path, "duplicate_rows", f"<way lane_id={lane_id}> appears twice")
        index_of[lane_id] = len(parsed)
        parsed.append(_read_way(path, way, lane_id, nodes))
    if not parsed:
        raise DataError(path, "empty", "the vector map has no <way> (lane segment)")

    def indices(lane_ids: list[int]) -> list[int]:
        return [index_of[i] for i in lane_ids if i in index_of]  # a pruned map drops links beyond it

    def neighbor(lane_id: int | None) -> int:
        return index_of.get(lane_id, -1) if lane_id is not None else -1

    centerlines = [way["centerline"] for way in parsed]
    return {
        "lane_ids": np.array([way["lane_id"] for way in parsed], np.int64),
        "centerlines": centerlines,
        "bounds": np.array([[*line.min(axis=0), *line.max(axis=0)] for line in centerlines], np.float64),
        "turn_direction": np.array([way["turn_direction"] for way in parsed], np.int8),
        "is_intersection": np.array([way["is_intersection"] for way in parsed], bool),
        "has_traffic_control": np.array([way["has_traffic_control"] for way in parsed], bool),
        "left_neighbor": np.array([neighbor(way["l_neighbor_id"]) for way in parsed], np.int64),
        "right_neighbor": np.array([neighbor(way["r_neighbor_id"]) for way in parsed], np.int64),
        "predecessors": [indices(way["predecessor"]) for way in parsed],
        "successors": [indices(way["successor"]) for way in parsed],
    }


def _read_way(path: Path, way: ET.Element, lane_id: int, nodes: dict[int, tuple[float, float]]) -> dict:
    where = f"<way lane_id={lane_id}>"
    tags: dict[str, str] = {}
    links: dict[str, list[int]] = {"predecessor": [], "successor": []}
    refs: list[int] = []
    for child in way:
        if child.tag == "nd":
            refs.append(_integer(path, child.get("ref"), f"{where} <nd> attribute 'ref'"))
        elif child.tag == "tag":
            key, value = child.get("k"), child.get("v")
            if key is None or value is None:
                raise DataError(path, "bad_field", f"{where} has a <tag> without 'k' or 'v'")
            if key in links:
                links[key].append(_integer(path, value, f"{where} tag {key!r}"))
            else:
                tags[key] = value
        else:
            raise DataError(path, "bad_field", f"{where} holds unknown element <{child.tag}>")
    missing = [key for key in REQUIRED_TAGS if key not in tags]
    if missing:
        raise DataError(path, "missing_column", f"{where} lacks tag(s) {missing}")
    unknown = [ref for ref in refs if ref not in nodes]
    if unknown:
        raise DataError(path, "bad_field", f"{where} <nd ref={unknown[0]}> names no <node>")
    if len(refs) < 2:
        raise DataError(path, "bad_field", f"{where} has {len(refs)} <nd> centerline node(s); at least 2 are needed")

    def choice(key: str, allowed: dict):
        if tags[key] not in allowed:
            raise DataError(path, "bad_field", f"{where} tag {key!r} = {tags[key]!r} is not one of {list(allowed)}")
        return allowed[tags[key]]

    def neighbor(key: str) -> int | None:
        return None if tags[key] == "None" else _integer(path, tags[key], f"{where} tag {key!r}")

    return {
        "lane_id": lane_id,
        "centerline": np.array([nodes[ref] for ref in refs], np.float64),
        "turn_direction": choice("turn_direction", TURN_DIRECTIONS),
        "is_intersection": choice("is_intersection", BOOLEANS),
        "has_traffic_control": choice("has_traffic_control", BOOLEANS),
        "l_neighbor_id": neighbor("l_neighbor_id"),
        "r_neighbor_id": neighbor("r_neighbor_id"),
        **links,
    }


def _integer(path: Path, text: str | None, what: str) -> int:
    try:
        return int(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DataError(path, "bad_field", f"{what} = {text!r} is not an integer") from None


def _number(path: Path, text: str | None, what: str) -> float:
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = float("nan")
    if not np.isfinite(value):
        raise DataError(path, "nan_coordinates", f"{what} = {text!r} is not a finite number")
    return value


def _read_raster(raster_path: Path, transform_path: Path) -> tuple[np.ndarray, np.ndarray]:
    raster = _load_npy(raster_path, memory_map=True)
    if raster.ndim != 2 or 0 in raster.shape:
        raise DataError(raster_path, "bad_field", f"the drivable-area raster has shape {raster.shape}, expected [H, W]")
    matrix = _load_npy(transform_path, memory_map=False)
    rigid = (
        matrix.shape == (3, 3)
        and np.issubdtype(matrix.dtype, np.number)
        and np.isfinite(matrix).all()
        and np.allclose(matrix[2], [0.0, 0.0, 1.0])
        and np.allclose(matrix[:2, :2] @ matrix[:2, :2].T, np.eye(2), atol=1e-6)
        and np.linalg.det(matrix[:2, :2]) > 0
    )
    if not rigid:
        detail = f"the SE(2) transform must be a finite 3x3 rigid motion, got {matrix.tolist()!r}"
        raise DataError(transform_path, "bad_field", detail)
    return raster, matrix.astype(np.float64)


def _load_npy(path: Path, memory_map: bool) -> np.ndarray:
    try:
        return np.load(path, mmap_mode="r" if memory_map else None, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise DataError(path, "unreadable", f"cannot read the .npy array ({type(error).__name__}: {error})") from None


def local_lanes(city_map: CityMap, scene: Scene, radius: float) -> tuple[Lanes, np.ndarray]:
    """The `Lanes` near the agents observed at the current step, and their indices into the city map."""
    current = scene.current_step
    positions = scene.agents.position[scene.agents.valid[:, current], current].astype(np.float64)  # [A, 2]
    low, high = city_map.bounds[:, :2] - HALF_LANE_WIDTH, city_map.bounds[:, 2:] + HALF_LANE_WIDTH  # [N, 2]
    # the lanes meeting the box around all the squares first, then those meeting one of the squares
    near = np.flatnonzero(
        (
            (low <= positions.max(axis=0, initial=-np.inf) + radius)
            & (high >= positions.min(axis=0, initial=np.inf) - radius)
        ).all(axis=1)
    )
    overlaps = ((low[near, None] <= positions + radius) & (high[near, None] >= positions - radius)).all(axis=-1)
    chosen = near[overlaps.any(axis=1)]
    chosen = chosen[np.argsort(city_map.lane_ids[chosen], kind="stable")]
    if chosen.size == 0:
        return Lanes.empty(scene.num_steps, NUM_LANE_POINTS), chosen
    centerline = resample_polylines([city_map.centerlines[i] for i in chosen], NUM_LANE_POINTS)
    left_normal = _left_normals(centerline)
    local_of = np.full(len(city_map.lane_ids), NO_LANE, np.int32)
    local_of[chosen] = np.arange(chosen.size)

    def linked(links: list[list[int]]) -> np.ndarray:
        rows = [[int(local_of[i]) for i in links[lane] if local_of[i] != NO_LANE] for lane in chosen]
        table = np.full((len(rows), max(1, *map(len, rows))), NO_LANE, np.int32)
        for row, local in enumerate(rows):
            table[row, : len(local)] = local
        return table

    def neighbor(city_index: np.ndarray) -> np.ndarray:
        return np.where(city_index >= 0, local_of[np.maximum(city_index, 0)], NO_LANE).astype(np.int32)

    lanes = Lanes(
        centerline=centerline,
        left_boundary=(centerline + HALF_LANE_WIDTH * left_normal).astype(np.float32),
        right_boundary=(centerline - HALF_LANE_WIDTH * left_normal).astype(np.float32),
        turn_direction=city_map.turn_direction[chosen].copy(),
        is_intersection=city_map.is_intersection[chosen].copy(),
        traffic_light=np.zeros((chosen.size, scene.num_steps), np.int8),
        predecessors=linked(city_map.predecessors),
        successors=linked(city_map.successors),
        left_neighbor=neighbor(city_map.left_neighbor[chosen]),
        right_neighbor=neighbor(city_map.right_neighbor[chosen]),
    )
    return lanes, chosen


def _left_normals(centerline: np.ndarray) -> np.ndarray:
    """Unit normals [L, P, 2] pointing left of the direction of travel (zero where a lane has no length)."""
    tangent = np.gradient(centerline.astype(np.float64), axis=1)
    length = np.linalg.norm(tangent, axis=-1, keepdims=True)
    unit = np.divide(tangent, length, out=np.zeros_like(tangent), where=length > 0)
    return np.stack([-unit[..., 1], unit[..., 0]], axis=-1)


def local_drivable_area(city_map: CityMap, scene: Scene, radius: float) -> DrivableArea:
    """Exact rectangles of the drivable pixels within `radius` of the box of every track's valid positions."""
    valid = scene.agents.valid
    points = scene.agents.position[valid].astype(np.float64)
    height, width = city_map.raster.shape
    pixel = np.rint(_apply(city_map.city_to_image, points))
    outside = ((pixel < 0) | (pixel >= [width, height])).any(axis=1)
    if outside.any():
        first = int(np.argmax(outside))
        agent, step = (int(index[first]) for index in np.nonzero(valid))
        raise DataError(
            city_map.raster_path,
            "map_not_covering",
            f"the {width}x{height} raster does not cover sequence {scene.metadata.get('file', scene.scene_id)}: "
            f"track {scene.agents.id[agent]!r} at step {step} is at city {points[first].round(2).tolist()}",
        )
    low, high = points.min(axis=0) - radius, points.max(axis=0) + radius
    corners = _apply(city_map.city_to_image, np.array([low, [high[0], low[1]], high, [low[0], high[1]]]))
    # argoverse-api reads row 0 and column 0 as not drivable
    column_from, row_from = np.maximum(np.floor(corners.min(axis=0)).astype(int), 1)
    column_to, row_to = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 1, [width, height])
    drivable = np.asarray(city_map.raster[row_from:row_to, column_from:column_to]) == 1
    rectangles = _pixel_rectangles(drivable)  # [G, 4] first column, end column, first row, last row
    rectangles += [column_from, column_from, row_from, row_from]
    u_from, u_to = rectangles[:, 0] - 0.5, rectangles[:, 1] - 0.5
    v_from, v_to = rectangles[:, 2] - 0.5, rectangles[:, 3] + 0.5
    image_corners = np.stack(
        [np.stack(corner, axis=-1) for corner in ((u_from, v_from), (u_to, v_from), (u_to, v_to), (u_from, v_to))],
        axis=1,
    )  # [G, 4, 2]
    image_to_city = np.linalg.inv(city_map.city_to_image)
    vertices = _apply(image_to_city, image_corners.reshape(-1, 2)).reshape(-1, 4, 2)
    return DrivableArea(vertices=vertices.astype(np.float32), num_vertices=np.full(len(vertices), 4, np.int32))


def _pixel_rectangles(mask: np.ndarray) -> np.ndarray:
    """Rectangles [G, 4] (first column, end column exclusive, first row, last row) whose union is `mask`.

    Each row's runs of True pixels are found at once; a run repeated with the same columns in the next
    row extends the rectangle above it, so straight, axis-aligned roads become a few rectangles.
    """
    padded = np.pad(mask, ((0, 0), (1, 1))).astype(np.int8)
    change = np.diff(padded, axis=1)
    rows, starts = np.nonzero(change == 1)
    _, ends = np.nonzero(change == -1)  # row-major order: the i-th end closes the i-th start
    if rows.size == 0:
        return np.zeros((0, 4), np.int64)
    order = np.lexsort((rows, ends, starts))
    rows, starts, ends = rows[order], starts[order], ends[order]
    continues = np.zeros(rows.size, bool)
    continues[1:] = (starts[1:] == starts[:-1]) & (ends[1:] == ends[:-1]) & (rows[1:] == rows[:-1] + 1)
    first = np.flatnonzero(~continues)
    last = np.append(first[1:], rows.size) - 1
    return np.stack([starts[first], ends[first], rows[first], rows[last]], axis=1).astype(np.int64)


def _apply(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[N, 2] points through a 3x3 homogeneous transform."""
    return points @ transform[:2, :2].T + transform[:2, 2]
