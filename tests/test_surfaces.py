"""ground_station/planning/surfaces.py: visible walls and their partition by l_max."""
import numpy as np
import pytest
from test_scene import scene

from ground_station.planning.surfaces import partition, visible_segments

pytestmark = pytest.mark.unit


def test_shared_wall_has_no_segment_and_partial_touch_cuts_only_that_part():
    s = scene(cuboids=[{"center": [100, 0], "size": [10, 10], "height_m": 5},
                       {"center": [110, 0], "size": [10, 10], "height_m": 5},
                       {"center": [100, 10], "size": [4, 10], "height_m": 5}])
    segs = visible_segments(s)
    assert not any(abs(g.start[0] - 105) < 1e-6 and abs(g.end[0] - 105) < 1e-6 for g in segs)
    # cuboid 0's east wall (east = 5) is touched by cuboid 2 only on north 98..102
    east = sorted((g for g in segs if g.cuboid == 0 and abs(g.start[1] - 5) < 1e-6 and abs(g.end[1] - 5) < 1e-6),
                  key=lambda g: min(g.start[0], g.end[0]))
    lengths = sorted(round(g.length_m, 2) for g in east)
    assert lengths == [3.0, 3.0]
    for g in segs:
        mid = (np.add(g.start, g.end)) / 2
        assert np.dot(g.normal, mid - np.asarray(s.cuboids[g.cuboid].center)) > 0


def test_partition_fewest_equal_parts():
    s = scene(cuboids=[{"center": [100, 0], "size": [50, 10], "height_m": 5}])
    parts = partition(visible_segments(s), 20.48)
    long_parts = [p for p in parts if p.length_m > 11]
    assert len(long_parts) == 6 and all(abs(p.length_m - 50 / 3) < 1e-9 for p in long_parts)
