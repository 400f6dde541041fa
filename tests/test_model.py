"""protocol/model.py (the model file) and protocol/model_fit.py (the fit from a flight log)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from protocol.errors import ConfigError
from protocol.model import AxisModel, UavModel, load_model, parse_model
from protocol.model_fit import (
    LOG_COLUMNS,
    FlightLog,
    fit_model,
    read_flight_log,
    simulate_linear,
    write_flight_log,
)

pytestmark = pytest.mark.unit
MODEL = load_model()


def test_model_file_and_exact_discretisation():
    assert MODEL.north.a1 == 0.0 and MODEL.north.a2 < 0 and MODEL.north.b3 > 0
    Ad, Bd = MODEL.discrete(0.05)
    A, B = MODEL.continuous()
    x, u = np.array([0, 1.0, 0.2, 0, -1.0, 0.1]), np.array([2.0, -1.0])
    fine = x.copy()
    for _ in range(5000):
        fine = fine + 1e-5 * (A @ fine + B @ u)
    assert np.allclose(Ad @ x + Bd @ u, fine, atol=1e-4)


def test_a_model_round_trips_through_its_file(tmp_path):
    f = tmp_path / "m.json"
    f.write_text(MODEL.to_json())
    again = load_model(f)
    assert (again.north, again.east) == (MODEL.north, MODEL.east)


@pytest.mark.parametrize("doc, needle", [
    ('{"axes": {"north": {"a1": 0}}}', "axes.east: missing key"),
    ('{"axes": {"north": {"a1": 0, "a2": -1, "a3": -2}, "east": {}}}', "axes.north.b3: missing key"),
    ('{"axes": {"north": {"a1": 0, "a2": 1, "a3": -2, "b3": -1}, "east": {"a1": 0, "a2": -1, "a3": -2, "b3": 1}}}',
     "axes.north: not a stable velocity-tracking model"),
    ('{"model": "second-order", "axes": {}}', "model: expected 'third-order-velocity-tracking'"),
    ('[1, 2]', "model: expected an object"),
    ('{"axes"', "model file"),
])
def test_model_file_errors_are_named(tmp_path, doc, needle):
    _refused_naming_the_file(tmp_path / "m.json", doc, load_model, needle)


def _refused_naming_the_file(path, text, load, needle):
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load(path)
    assert path.name in str(err.value) and needle in str(err.value)


def _synthetic_log(truth: AxisModel, n: int = 2400, dt: float = 0.05, seed: int = 0) -> FlightLog:
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-3, 3, (n // 40, 2)), 40, axis=0)
    resp = [simulate_linear(truth, u[:, i], dt) for i in range(2)]
    pos = np.column_stack([r[:, 0] for r in resp])
    vel = np.column_stack([r[:, 1] for r in resp]) + 0.01 * rng.standard_normal((n, 2))
    return FlightLog(dt, u, pos, vel, "synthetic")


def test_the_fit_recovers_a_known_model_from_its_log(tmp_path):
    truth = AxisModel(0.0, -9.0, -6.0, 9.0)
    path = tmp_path / "flight.csv"
    write_flight_log(path, _synthetic_log(truth))
    assert path.read_text().splitlines()[0] == ",".join(LOG_COLUMNS)
    m = fit_model(read_flight_log(path))
    assert m.north.a2 == pytest.approx(-9.0, rel=0.02) and m.north.a3 == pytest.approx(-6.0, rel=0.02)
    assert m.north.b3 == -m.north.a2 and m.meta["fit"]["east"]["nrmse_velocity"] < 0.05
    assert isinstance(parse_model(json.loads(m.to_json())), UavModel)


def test_an_unevenly_sampled_log_is_resampled(tmp_path):
    log = _synthetic_log(AxisModel(0.0, -9.0, -6.0, 9.0))
    path = tmp_path / "flight.csv"
    write_flight_log(path, log)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:1] + lines[1::2] + []) + "\n")     # every other sample: 0.1 s apart
    again = read_flight_log(path)
    assert again.sample_s == pytest.approx(0.1) and len(again.u) == pytest.approx(len(log.u) / 2, abs=2)


@pytest.mark.parametrize("text, needle", [
    ("t_s,u_north_m_s\n0,1\n", "missing columns u_east_m_s"),
    ("", "no samples"),
    (",".join(LOG_COLUMNS) + "\n" + "0,1,2,3,4,5,x\n" * 200, "could not convert"),
    (",".join(LOG_COLUMNS) + "\n" + "".join(f"{k * 0.05},1,2,3,4,5,nan\n" for k in range(200)), "non-finite"),
    (",".join(LOG_COLUMNS) + "\n" + "0,1,2,3,4,5,6\n" * 200, "increasing time"),
])
def test_bad_flight_logs_are_named(tmp_path, text, needle):
    _refused_naming_the_file(tmp_path / "bad.csv", text, read_flight_log, needle)


