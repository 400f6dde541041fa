"""simulator/world.py: the world loop in process (no agents): truth at its rate, UWB
within a fleet, frames only for vehicles in the air and subscribed to."""
import csv
import threading

import numpy as np
import pytest

from ground_station.launcher import free_tcp_port
from protocol.keys import Keys
from simulator.sensors import NoiseSettings
from simulator.world import SimConfig, World

pytestmark = pytest.mark.unit


class Recorder:
    def __init__(self, key, sink, subscribed=True):
        self.key, self.sink, self.has_subscribers = key, sink, subscribed

    def put(self, msg):
        self.sink.append((self.key, msg))


class StandInBus:
    def __init__(self):
        self.sent = []

    def publisher(self, key, cls):
        return Recorder(key, self.sent)


@pytest.fixture
def world(tmp_path):
    w = World(SimConfig(start_ne=((0.0, 0.0), (0.0, 10.0), (5.0, 0.0)), port_offset=free_tcp_port() % 2000 + 3000,
                        gcs_link=False, speed=200.0, noise=NoiseSettings.off(), out_dir=str(tmp_path)))
    yield w
    w.close()


def test_truth_is_logged_at_its_rate_in_the_mission_frame(world, tmp_path):
    world.run(threading.Event(), sim_duration_s=2.0)
    world.close()
    rows = list(csv.DictReader(open(tmp_path / "truth.csv")))
    assert {r["uav"] for r in rows} == {"1", "2", "3"}
    per_uav = [r for r in rows if r["uav"] == "2"]
    assert 39 <= len(per_uav) <= 41, "20 Hz for 2 s"
    assert float(per_uav[-1]["east_m"]) == pytest.approx(10.0, abs=1e-6), "on the ground where it started"


def test_uwb_ranges_stay_within_a_fleet_and_frames_need_flight(world):
    bus = StandInBus()
    world.attach_bus(bus, [Keys("a"), Keys("a"), Keys("b")])
    world.run(threading.Event(), sim_duration_s=1.0)
    ranges = [m for k, m in bus.sent if "uwb" in k]
    assert ranges and {(m.uav_a, m.uav_b) for m in ranges} == {(1, 2)}, "no ranges across fleets"
    assert np.allclose([m.range_m for m in ranges], 10.0)
    assert not [k for k, _ in bus.sent if "camera" in k], "no frames on the ground"


def test_uwb_ranges_stay_within_a_team(tmp_path):
    w = World(SimConfig(start_ne=((0.0, 0.0), (0.0, 10.0), (0.0, 20.0), (0.0, 30.0)), team_size=2,
                        port_offset=free_tcp_port() % 2000 + 5000, gcs_link=False, speed=200.0,
                        noise=NoiseSettings.off(), out_dir=str(tmp_path)))
    bus = StandInBus()
    w.attach_bus(bus, [Keys("a")] * 4)
    w.run(threading.Event(), sim_duration_s=1.0)
    w.close()
    assert {(m.uav_a, m.uav_b) for k, m in bus.sent if "uwb" in k} == {(1, 2), (3, 4)}, "teams of two"
