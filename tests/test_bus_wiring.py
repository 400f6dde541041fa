"""uav_agent/bus_wiring.py: an agent's publishers, subscriptions and queryables on a real router."""
import numpy as np
import pytest

from protocol import codec
from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.keys import Keys
from protocol.messages import CaptureOrder, PredictedTrajectory, UavState
from uav_agent.bus_wiring import wire

from conftest import wait_for

pytestmark = pytest.mark.process
KEYS = Keys("wiring")


class Recorder:
    def __init__(self):
        self.got = []

    def on_prediction(self, msg):
        self.got.append(("prediction", msg.uav_id))

    def on_state(self, msg):
        self.got.append(("state", msg.uav_id))

    def on_peer_alive(self, key, alive):
        self.got.append(("alive", alive))

    def on_capture_order(self, msg):
        self.got.append(("capture", msg.constellation))

    def on_plan(self, payload):
        return b"plan:" + payload

    def on_command(self, payload):
        return b"command:" + payload

    def history_replies(self, payload):
        return [b"e1", b"e2"]


def _state(uav_id):
    return UavState(uav_id=uav_id, t_s=1.0, north_m=0.0, east_m=0.0, down_m=-50.0, vn_m_s=0.0, ve_m_s=0.0,
                    vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")


def _prediction(uav_id):
    return PredictedTrajectory(uav_id=uav_id, t0_s=1.0, dt_s=0.05, step=0, down_m=-50.0, yaw_deg=0.0,
                               states=np.zeros((5, 6)), formation=np.zeros((5, 3)))


def test_a_follower_hears_its_leader_only_and_answers_its_queries(router, bus):
    leader_side = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    try:
        rec = Recorder()
        pubs = wire(bus, KEYS, 2, "follower", (1,), rec)
        assert pubs.prediction is None and pubs.capture is None, "a follower predicts nothing for others"
        lead = leader_side.publisher(KEYS.prediction(1), PredictedTrajectory)
        state = leader_side.publisher(KEYS.state(1), UavState)
        capture = leader_side.publisher(KEYS.capture, CaptureOrder)
        leader_side.declare_token(KEYS.alive("agent", 1))
        assert wait_for(lambda: ("alive", True) in rec.got, 5.0)
        assert wait_for(lambda: (lead.put(_prediction(1)), ("prediction", 1) in rec.got)[1], 5.0)
        lead.put(_prediction(3))                     # another UAV speaking on the leader's key
        state.put(_state(1))
        capture.put(CaptureOrder(mission_id="m", step=0, constellation=4, capture_t_s=2.0))
        assert wait_for(lambda: ("state", 1) in rec.got and ("capture", 4) in rec.got, 5.0)
        assert ("prediction", 3) not in rec.got
        assert leader_side.request(KEYS.plan(2), b"p", 2.0) == [b"plan:p"]
        assert leader_side.request(KEYS.command(2), b"c", 2.0) == [b"command:c"]
        assert leader_side.request(KEYS.history(2), b"", 2.0) == [b"e1", b"e2"]
    finally:
        leader_side.close()


def test_a_leader_publishes_its_prediction_and_capture_orders(router, bus):
    rec = Recorder()
    pubs = wire(bus, KEYS, 1, "leader", (2,), rec)
    listener = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    try:
        got = []
        listener.subscribe(KEYS.prediction(1), PredictedTrajectory, got.append)
        assert wait_for(lambda: (pubs.prediction.put(_prediction(1)), bool(got))[1], 5.0)
        assert codec.decode(PredictedTrajectory, codec.encode(got[0])).uav_id == 1
    finally:
        listener.close()
