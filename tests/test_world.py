"""simulator/world.py: the world loop in process (no agents): truth at its rate, UWB
within a fleet, frames only for vehicles in the air and subscribed to."""
import csv
import time
import types
import threading

import numpy as np
import pytest

from ground_station.operations.launcher import free_tcp_port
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

    def subscribe(self, key, cls, handler, inline=False):
        pass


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


def test_each_team_streams_on_its_own_phase_and_a_team_on_one_instant(world):
    """Telemetry and frames of fleet b's team come half a period after fleet a's; that
    team's two vehicles stay on the same instants."""
    world.attach_bus(StandInBus(), [Keys("a"), Keys("a"), Keys("b")])
    sent, frames = {1: [], 2: [], 3: []}, []
    for ap in world.autopilots:
        ap.links[0].send = lambda msg, uav=ap.sysid: sent[uav].append((world.t_s, msg.get_type()))
    world._publish_frames = lambda vehicles: frames.append((world.t_s, tuple(vehicles)))
    world.run(threading.Event(), sim_duration_s=1.0)
    position_times = {u: np.array([t for t, kind in sent[u] if kind == "LOCAL_POSITION_NED"]) for u in sent}
    frame_times = {v: np.array([t for t, vehicles in frames if vehicles == v][1:]) for v in ((0, 1), (2,))}
    past = lambda times, period: (times + 1e-6) % period
    assert len(position_times[1]) == 20 and np.array_equal(position_times[1], position_times[2])
    assert np.allclose(past(position_times[1], 0.05), 0.0, atol=1e-5) and len(position_times[3]) == 20
    assert np.allclose(past(position_times[3], 0.05), 0.02, atol=1e-5), "0.05 s / 2 fleets, on the 0.01 s tick"
    assert len(frame_times[(0, 1)]) >= 4 and np.allclose(past(frame_times[(0, 1)], 0.2), 0.0, atol=1e-5)
    assert len(frame_times[(2,)]) >= 4 and np.allclose(past(frame_times[(2,)], 0.2), 0.1, atol=1e-5)


def test_the_teams_of_one_fleet_stream_on_phases_of_their_own(tmp_path):
    w = World(SimConfig(start_ne=((0.0, 0.0), (0.0, 10.0), (0.0, 20.0), (0.0, 30.0)), team_size=2,
                        port_offset=free_tcp_port() % 2000 + 7000, gcs_link=False, speed=200.0,
                        noise=NoiseSettings.off(), out_dir=str(tmp_path)))
    w.attach_bus(StandInBus(), [Keys("a")] * 4)
    phases = [ap.stream_phase_s for ap in w.autopilots]
    w.close()
    assert phases[0] == phases[1] == 0.0 and phases[2] == phases[3] == pytest.approx(0.02)
    lockstep = World(SimConfig(start_ne=((0.0, 0.0), (0.0, 10.0), (0.0, 20.0), (0.0, 30.0)), team_size=2,
                               lockstep=True, port_offset=free_tcp_port() % 2000 + 9000, gcs_link=False,
                               noise=NoiseSettings.off(), out_dir=str(tmp_path)))
    lockstep.attach_bus(StandInBus(), [Keys("a")] * 4)
    assert [ap.stream_phase_s for ap in lockstep.autopilots] == [0.0] * 4, "in lockstep all on the boundaries"
    lockstep.close()


def test_a_tick_while_the_bus_is_being_attached_finds_nothing_half_made(world):
    """attach_bus runs beside the world's thread, and each publisher it declares can take
    long (the router across a slow link): the world's ticks in between go on."""
    class DeclaringSlowly(StandInBus):
        def publisher(self, key, cls):
            world._periodic()
            return super().publisher(key, cls)
    bus = DeclaringSlowly()
    world.attach_bus(bus, [Keys("a")] * 3)
    world.run(threading.Event(), sim_duration_s=0.5)
    assert any(key == Keys("a").uwb(1) for key, _ in bus.sent), "then it streams"


class AnsweringBus(StandInBus):
    """Visions that answer each frame ``delay_s`` after it (or never: None)."""
    def __init__(self, delay_s):
        super().__init__()
        self.delay_s, self.handlers, self.instants = delay_s, {}, 0

    def subscribe(self, key, cls, handler, inline=False):
        self.handlers[key] = handler

    def frames(self, world, vehicles):
        t = world.t_s
        self.instants += 1
        for i in vehicles:
            if self.delay_s is not None:
                answer = lambda i=i: self.handlers[Keys("a").features(i + 1)](types.SimpleNamespace(t_s=t))
                threading.Timer(self.delay_s, answer).start()
        return list(vehicles)


@pytest.mark.parametrize("delay_s", [0.03, None])
def test_in_lockstep_the_world_waits_for_the_visions_answers(tmp_path, delay_s):
    """Before a team's next frames the world waits (bounded) until every vision answered
    the last ones; a vision that never answers costs one bounded wait per frame."""
    bound_s = 0.1 if delay_s is None else 0.5             # an answer is never late for its bound on a busy machine
    w = World(SimConfig(start_ne=((0.0, 0.0), (0.0, 10.0)), lockstep=True, lockstep_wait_s=bound_s,
                        port_offset=free_tcp_port() % 2000 + 11000, gcs_link=False, noise=NoiseSettings.off(),
                        out_dir=str(tmp_path)))
    bus = AnsweringBus(delay_s)
    w.attach_bus(bus, [Keys("a")] * 2)
    w._publish_frames = lambda vehicles: bus.frames(w, vehicles)
    t0 = time.monotonic()
    w.run(threading.Event(), sim_duration_s=1.0)
    wall_s = time.monotonic() - t0
    w.close()
    waits = bus.instants - 1
    assert waits >= 4, "frames every 0.2 s"
    if delay_s is None:
        assert w.vision_misses == waits and wall_s >= waits * bound_s, "each frame after the first waited its bound"
    else:
        assert w.vision_misses == 0 and wall_s >= waits * delay_s, "each frame after the first waited for the answer"


def test_rtk_gnss_error_is_a_survey_receivers_about_2_cm_horizontal_and_3_cm_vertical():
    from simulator.sensors import NavigationNoise, NoiseSettings
    nav = NavigationNoise(400, NoiseSettings.rtk(), np.random.default_rng(3))
    err = np.array([nav.position(np.zeros((400, 3))) for _ in range(5) if nav.step(1.0) is None])
    horizontal = np.sqrt((err[..., :2] ** 2).sum(axis=-1).mean())
    vertical = np.sqrt((err[..., 2] ** 2).mean())
    assert 0.015 <= horizontal <= 0.025
    assert 0.022 <= vertical <= 0.036
    h, v = NoiseSettings.rtk().gnss_accuracy_m()
    assert h == pytest.approx(horizontal, rel=0.25) and v == pytest.approx(vertical, rel=0.25), "as it says"


def test_each_autopilot_states_its_receivers_accuracy_and_fix_as_simulated():
    from pymavlink.dialects.v20 import common as mav
    from simulator.autopilot import AutopilotSettings
    from simulator.world import with_receiver
    rtk, metre = (with_receiver(AutopilotSettings(), n) for n in (NoiseSettings.rtk(), NoiseSettings()))
    assert rtk.gnss_fix_type == mav.GPS_FIX_TYPE_RTK_FIXED and 0.015 < rtk.gnss_h_acc_m < 0.03
    assert metre.gnss_fix_type == mav.GPS_FIX_TYPE_3D_FIX and 1.0 < metre.gnss_h_acc_m < 2.0


def test_a_swap_accepted_on_the_ground_happens_even_if_the_vehicle_arms_within_the_tick(world):
    world.batteries.charge[:] = 0.3
    assert world.swap_refusal(1) == ""
    world.swaps.append(1)                           # accepted on the bus thread ...
    world.autopilots[1].armed = True                # ... and the start's arming came first in the tick
    world._swap_batteries()
    assert world.batteries.charge[1] == 1.0 and world.batteries.charge[0] == 0.3
