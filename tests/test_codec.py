"""Unit tests of the message catalogue and its codec."""
import dataclasses

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import codec
from protocol import messages as m
from protocol.errors import ProtocolError

pytestmark = pytest.mark.unit

finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e9, max_value=1e9)


def _strategy_for(cls):
    hints = {f.name: f for f in dataclasses.fields(cls)}
    parts = {}
    for name, f in hints.items():
        spec = next(s for s in codec._specs(cls) if s.name == name)
        if spec.kind is np.ndarray:
            cols = spec.shape[1] if spec.shape and len(spec.shape) == 2 and spec.shape[1] else 3
            cols *= 1 if spec.columns_multiple_of is None else 2     # e.g. two followers' formation
            flat = spec.shape is not None and len(spec.shape) == 1
            parts[name] = st.integers(0, 60).flatmap(
                lambda n, c=cols, flat=flat: st.lists(finite, min_size=n * c, max_size=n * c).map(
                    lambda v, c=c, flat=flat: np.array(v, float).reshape(-1 if flat else (-1, c))))
        elif spec.kind is float:
            parts[name] = st.floats(spec.lo if spec.lo is not None else -1e9,
                                    spec.hi if spec.hi is not None else 1e9, allow_nan=False)
        elif spec.kind is int:
            parts[name] = st.integers(int(spec.lo) if spec.lo is not None else -2**31,
                                      int(spec.hi) if spec.hi is not None else 2**31)
        elif spec.kind is bool:
            parts[name] = st.booleans()
        elif spec.kind is str:
            parts[name] = st.sampled_from(spec.choices) if spec.choices else st.text(max_size=min(40, spec.max_len))
        elif spec.kind is bytes:
            parts[name] = st.binary(max_size=200)
    return st.builds(cls, **parts)


def test_a_formation_whose_columns_are_not_per_follower_is_refused():
    bad = m.PredictedTrajectory(uav_id=1, t0_s=0.0, dt_s=0.05, step=0, down_m=-50.0, yaw_deg=0.0,
                                states=np.zeros((5, 6)), formation=np.zeros((5, 4)))
    with pytest.raises(ProtocolError, match="formation.*not a positive multiple of 3"):
        codec.decode(m.PredictedTrajectory, codec.encode(bad))


def _same(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("cls", m.CATALOGUE, ids=lambda c: c.TYPE)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_round_trip(cls, data):
    msg = data.draw(_strategy_for(cls))
    _same(msg, codec.decode(cls, codec.encode(msg)))


def _prediction(states=None):
    return m.PredictedTrajectory(uav_id=1, t0_s=2.0, dt_s=0.05, step=0, down_m=-50.0, yaw_deg=90.0,
                                 states=np.zeros((50, 6)) if states is None else states,
                                 formation=np.zeros((50, 3)))


def _body(msg):
    return msgpack.unpackb(codec.encode(msg), raw=False)


def _decode_body(cls, body):
    return codec.decode(cls, msgpack.packb(body, use_bin_type=True))


def test_arrays_travel_as_float64_bytes():
    body = _body(_prediction(np.arange(300.0).reshape(50, 6)))
    shape, raw = body["states"]
    assert shape == [50, 6] and len(raw) == 50 * 6 * 8
    assert np.frombuffer(raw, "<f8")[7] == 7.0


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.pop("t0_s"), "t0_s"),
    (lambda b: b.update(extra=1), "extra"),
    (lambda b: b.update(t0_s="soon"), "t0_s"),
    (lambda b: b.update(t0_s=float("nan")), "t0_s"),
    (lambda b: b.update(dt_s=float("inf")), "dt_s"),
    (lambda b: b.update(dt_s=-1.0), "dt_s"),
    (lambda b: b.update(uav_id=True), "uav_id"),
    (lambda b: b.update(uav_id=0), "uav_id"),
    (lambda b: b.update(states=[[50, 5], b"\0" * 8 * 250]), "states"),
    (lambda b: b.update(states=[[50, 6], b"\0" * 8]), "states"),
    (lambda b: b.update(states=[[1, 6], np.full(6, np.nan).tobytes()]), "states"),
    (lambda b: b.update(states=[1, 2]), "states"),
    (lambda b: b.update(_v=99), "_v"),
    (lambda b: b.update(_t="uwb_range"), "_t"),
])
def test_bad_fields_are_named(mutate, field):
    body = _body(_prediction())
    mutate(body)
    with pytest.raises(ProtocolError) as err:
        _decode_body(m.PredictedTrajectory, body)
    assert err.value.field == field


def test_choices_are_enforced():
    body = _body(m.MissionCommand(mission_id="x", command="start"))
    body["command"] = "explode"
    with pytest.raises(ProtocolError, match="command"):
        _decode_body(m.MissionCommand, body)


def test_oversize_and_garbage_payloads():
    with pytest.raises(ProtocolError, match="payload"):
        codec.decode(m.UwbRange, b"\0" * (codec.MAX_PAYLOAD_BYTES + 1))
    with pytest.raises(ProtocolError, match="payload"):
        codec.decode(m.UwbRange, b"\xc1\xc1")
    with pytest.raises(ProtocolError, match="payload"):
        codec.decode(m.UwbRange, msgpack.packb([1, 2]))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_crash(raw):
    for cls in m.CATALOGUE:
        try:
            codec.decode(cls, raw)
        except ProtocolError:
            pass


