"""The zenoh layer: typed messages through a real router on loopback."""
import time

import numpy as np
import pytest
from conftest import wait_for

from protocol import messages as m
from protocol.bus import Bus, ZenohOptions, zenoh_config

pytestmark = pytest.mark.process


def test_typed_messages_flow_and_bad_ones_are_dropped(router, bus):
    other = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    try:
        got = []
        bus.subscribe("mc/test/x", m.PredictedTrajectory, got.append)
        pub = other.publisher("mc/test/x", m.PredictedTrajectory)
        msg = m.PredictedTrajectory(uav_id=1, t0_s=1.0, dt_s=0.05, step=2, down_m=-50.0, yaw_deg=0.0,
                                    states=np.arange(300.0).reshape(50, 6), formation=np.zeros((50, 3)))
        assert wait_for(lambda: (pub.put(msg), bool(got))[1], 5.0)
        assert np.array_equal(got[0].states, msg.states) and got[0].step == 2
        other.session.put("mc/test/x", b"\x93garbage")
        assert wait_for(lambda: bus.drops["mc/test/x"] >= 1, 3.0)
        pub.put(msg)
        assert wait_for(lambda: len(got) >= 2, 3.0), "the subscriber keeps running after a bad message"
    finally:
        other.close()


def test_slow_handler_does_not_block_zenoh(router, bus):
    other = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    try:
        seen = []
        bus.subscribe("mc/test/slow", m.UwbRange, lambda msg: (time.sleep(0.05), seen.append(msg)))
        fast = []
        bus.subscribe("mc/test/fast", m.UwbRange, fast.append)
        pub_s, pub_f = other.publisher("mc/test/slow", m.UwbRange), other.publisher("mc/test/fast", m.UwbRange)
        time.sleep(0.5)
        r = m.UwbRange(t_s=0.0, uav_a=1, uav_b=2, range_m=1.0)
        for _ in range(10):
            pub_s.put(r)
        pub_f.put(r)
        assert wait_for(lambda: len(fast) == 1, 3.0)
        assert wait_for(lambda: len(seen) == 10, 5.0)
    finally:
        other.close()


def test_liveliness_and_queryable(router, bus):
    other = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    changes = []
    bus.watch_liveliness("mc/test/alive/**", lambda k, alive: changes.append((k, alive)))
    other.declare_token("mc/test/alive/agent/7")
    other.queryable("mc/test/q", lambda payload: b"echo:" + payload)
    assert wait_for(lambda: ("mc/test/alive/agent/7", True) in changes, 3.0)
    assert wait_for(lambda: bus.request("mc/test/q", b"hi", 1.0) == [b"echo:hi"], 5.0)
    other.close()
    assert wait_for(lambda: ("mc/test/alive/agent/7", False) in changes, 3.0)


def test_camera_frames_cross_the_router_through_shared_memory_and_small_messages_do_not(router, bus):
    """Between processes of one host zenoh hands large payloads over in shared memory
    (its default for messages over 3 KB): a 640x480 frame is not copied through the
    router's sockets."""
    other = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    try:
        frames, ranges = [], []
        sub_f = bus.subscribe("mc/test/cam", m.DownwardFrame, frames.append, inline=True)
        sub_r = bus.subscribe("mc/test/uwb", m.UwbRange, ranges.append)
        pub_f, pub_r = other.publisher("mc/test/cam", m.DownwardFrame), other.publisher("mc/test/uwb", m.UwbRange)
        frame = m.DownwardFrame(uav_id=1, t_s=0.0, width_px=640, height_px=480, hfov_deg=90.0, roll_deg=0.0,
                                pitch_deg=0.0, yaw_deg=0.0, image=bytes(640 * 480))
        # the first frames may cross the sockets while the sessions agree on shared memory
        assert wait_for(lambda: (pub_f.put(frame), pub_r.put(m.UwbRange(t_s=0.0, uav_a=1, uav_b=2, range_m=1.0)),
                                 sub_f.shared >= 10 and len(ranges) >= 10)[-1], 20.0, step_s=0.05), \
            (sub_f.received, sub_f.shared)
        assert frames[-1].image == frame.image
        assert sub_r.shared == 0 and sub_r.received >= 10
    finally:
        other.close()
