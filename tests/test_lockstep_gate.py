"""uav_agent/lockstep_gate.py: the follower's bounded wait for the leader's prediction."""
import threading
import time

import pytest

from uav_agent.lockstep_gate import LockstepGate

pytestmark = pytest.mark.unit


def test_no_wait_before_the_leader_was_ever_heard():
    gate = LockstepGate(wait_s=1.0)
    t0 = time.monotonic()
    assert not gate.wait_for(1.0) and time.monotonic() - t0 < 0.05 and gate.waited == 0


def test_waits_until_the_prediction_of_this_instant_arrives():
    gate = LockstepGate(wait_s=2.0)
    gate.note_prediction(0.95)
    threading.Timer(0.1, gate.note_prediction, args=(1.0,)).start()
    t0 = time.monotonic()
    assert gate.wait_for(1.0)
    assert 0.05 < time.monotonic() - t0 < 1.0 and (gate.waited, gate.missed) == (1, 0)


def test_a_miss_is_bounded_and_not_waited_for_again_until_the_leader_is_heard():
    gate = LockstepGate(wait_s=0.1)
    gate.note_prediction(0.95)
    t0 = time.monotonic()
    assert not gate.wait_for(1.0) and 0.09 < time.monotonic() - t0 < 0.5 and gate.missed == 1
    t0 = time.monotonic()
    assert not gate.wait_for(1.05) and time.monotonic() - t0 < 0.05, "still unheard: no second wait"
    gate.note_prediction(1.1)
    assert gate.wait_for(1.1) and gate.waited == 2
