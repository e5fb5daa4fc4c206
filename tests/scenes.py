"""Lane building shared by the hand-built test scenes (tests/{eval,rl,dl}/…scenes.py)."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import NO_LANE, Lanes


def _links(rows: list[list[int]]) -> np.ndarray:
    table = np.full((len(rows), max(1, max(map(len, rows), default=0))), NO_LANE, np.int32)
    for lane, others in enumerate(rows):
        table[lane, : len(others)] = others
    return table


def lanes_from_centerlines(
    centerline: np.ndarray,
    num_steps: int,
    half_width: float = 1.75,
    successors: list[list[int]] | None = None,
    left: dict[int, int] | None = None,
    right: dict[int, int] | None = None,
    turn_direction: np.ndarray | None = None,
    is_intersection: np.ndarray | None = None,
    traffic_light: np.ndarray | None = None,
) -> Lanes:
    """Lanes along `centerline` [L, P, 2], boundaries `half_width` to either side of travel.

    `successors[l]` lists the lanes that follow lane l (their predecessors are filled in to match);
    `left`/`right` map a lane to its neighbour on that side (the neighbour's opposite side is set too).
    """
    centerline = np.asarray(centerline, np.float64)
    count = len(centerline)
    tangent = np.gradient(centerline, axis=1)
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)  # left of travel
    following = successors or [[] for _ in range(count)]
    preceding: list[list[int]] = [[] for _ in range(count)]
    for lane, others in enumerate(following):
        for other in others:
            preceding[other].append(lane)
    left_neighbor = np.full(count, NO_LANE, np.int32)
    right_neighbor = np.full(count, NO_LANE, np.int32)
    for lane, other in (left or {}).items():
        left_neighbor[lane], right_neighbor[other] = other, lane
    for lane, other in (right or {}).items():
        right_neighbor[lane], left_neighbor[other] = other, lane
    return Lanes(
        centerline=centerline.astype(np.float32),
        left_boundary=(centerline + half_width * normal).astype(np.float32),
        right_boundary=(centerline - half_width * normal).astype(np.float32),
        turn_direction=np.zeros(count, np.int8) if turn_direction is None else turn_direction,
        is_intersection=np.zeros(count, bool) if is_intersection is None else is_intersection,
        traffic_light=np.zeros((count, num_steps), np.int8) if traffic_light is None else traffic_light,
        predecessors=_links(preceding),
        successors=_links(following),
        left_neighbor=left_neighbor,
        right_neighbor=right_neighbor,
    )
