import dataclasses

import numpy as np
from dl_scenes import make_scene

from hybrid.data.scene import DrivableArea, Lanes
from hybrid.dl.calibration import calibrate_key_positions

EAST, WEST, NORTH = 0.0, np.pi, np.pi / 2


def road_scene(half_width: float = 4.0):
    """One east-west road: lane 0 runs east at y = -1.75, lane 1 runs west at y = +1.75."""
    base = make_scene(0, num_agents=2, num_roads=1)
    x = np.linspace(-30, 30, 13)
    east = np.stack([x, np.full_like(x, -1.75)], -1)
    west = np.stack([x[::-1], np.full_like(x, 1.75)], -1)
    centerline = np.stack([east, west]).astype(np.float32)
    lanes = dataclasses.replace(base.lanes, centerline=centerline, left_boundary=centerline, right_boundary=centerline)
    box = np.array([[-30, -half_width], [30, -half_width], [30, half_width], [-30, half_width]], np.float32)
    return dataclasses.replace(base, lanes=lanes, drivable_area=DrivableArea.from_polygons([box]))


def calibrate(points, headings, scene, lane_distance=3.0, tolerance=60.0):
    positions = np.asarray(points, np.float32).reshape(-1, 1, 1, 2)
    headings = np.asarray(headings, np.float64).reshape(-1, 1, 1)
    calibrated, stats = calibrate_key_positions(
        positions, headings, np.zeros(len(positions), np.int64), [scene], lane_distance, tolerance
    )
    return calibrated.reshape(-1, 2), stats


def test_off_road_point_goes_to_the_lane_of_its_direction():
    scene = road_scene()
    calibrated, stats = calibrate([[10.0, -8.0], [10.0, -8.0]], [EAST, WEST], scene)
    np.testing.assert_allclose(calibrated[0], [10.0, -1.75], atol=1e-5)  # nearest lane, same direction
    np.testing.assert_allclose(calibrated[1], [10.0, 1.75], atol=1e-5)  # farther lane, but the right way
    assert stats["rectified_fraction"] == 1.0
    assert stats["key_dac_raw"] == 0.0 and stats["key_dac_calibrated"] == 1.0


def test_on_road_point_near_a_lane_is_untouched():
    scene = road_scene()
    calibrated, stats = calibrate([[5.0, -1.0], [-3.0, 2.5]], [EAST, NORTH], scene)
    np.testing.assert_array_equal(calibrated, np.float32([[5.0, -1.0], [-3.0, 2.5]]))
    assert stats == {"rectified_fraction": 0.0, "key_dac_raw": 1.0, "key_dac_calibrated": 1.0}


def test_drivable_but_far_from_every_lane_is_moved():
    scene = road_scene(half_width=12.0)
    calibrated, stats = calibrate([[0.0, 7.0]], [WEST], scene)
    np.testing.assert_allclose(calibrated[0], [0.0, 1.75], atol=1e-5)
    assert stats["rectified_fraction"] == 1.0 and stats["key_dac_raw"] == 1.0


def test_no_lane_of_the_right_direction_leaves_the_point():
    calibrated, stats = calibrate([[10.0, -8.0]], [NORTH], road_scene())
    np.testing.assert_array_equal(calibrated, np.float32([[10.0, -8.0]]))
    assert stats["rectified_fraction"] == 0.0 and stats["key_dac_calibrated"] == 0.0


def test_no_map_changes_nothing():
    scene = road_scene()
    scene = dataclasses.replace(scene, lanes=Lanes.empty(scene.num_steps), drivable_area=None)
    calibrated, stats = calibrate([[10.0, -8.0]], [EAST], scene)
    np.testing.assert_array_equal(calibrated, np.float32([[10.0, -8.0]]))
    assert stats == {"rectified_fraction": 0.0}  # no DAC without a map, never a made-up value
