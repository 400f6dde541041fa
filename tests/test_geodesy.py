"""protocol/geodesy.py: the mission frame and WGS84."""
import numpy as np
import pytest

from protocol.geodesy import to_geodetic, to_mission_frame
from protocol.scene import Origin

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("origin", [Origin(47.3977, 8.5456, 488.0), Origin(-33.86, 151.21, 300.0),
                                    Origin(64.1, -21.9, 10.0)])
def test_poses_convert_to_wgs84_and_back_within_a_centimetre(origin):
    rng = np.random.default_rng(1)
    n, e, d = rng.uniform(-5000, 5000, 50), rng.uniform(-5000, 5000, 50), rng.uniform(-120, 0, 50)
    lat, lon, alt = to_geodetic(origin, n, e, d)
    back = np.array(to_mission_frame(origin, lat, lon, alt))
    assert np.abs(back - np.array([n, e, d])).max() < 0.01
    assert np.allclose(alt, origin.alt_amsl_m - d, atol=5.0), "up to the earth's curvature over 5 km"


def test_a_degree_of_latitude_is_about_111_km():
    lat, _, _ = to_geodetic(Origin(47.0, 8.0, 0.0), 111_195.0, 0.0)
    assert abs(lat - 48.0) < 0.01
