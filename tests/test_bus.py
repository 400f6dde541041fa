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
