import pytest

from protocol.bus import ZenohOptions, zenoh_config
from protocol.config import load_settings
from protocol.errors import ConfigError

pytestmark = pytest.mark.unit


def test_defaults_file_and_overrides(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("fleet: blue\ncontrol: {horizon: 25, period_s: 0.1}\n")
    s = load_settings(f, control__horizon=30)
    assert s.fleet == "blue" and s.control.horizon == 30 and s.control.period_s == 0.1
    assert s.mission.capture_position_tol_m == 0.2


@pytest.mark.parametrize("text, key", [("colour: red\n", "colour"), ("control: {horizn: 3}\n", "control.horizn"),
                                       ("control: {horizon: many}\n", "control.horizon"), ("[1, 2]\n", "mapping")])
def test_bad_config_names_the_key(tmp_path, text, key):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_settings(f)


def test_local_preset_refuses_other_hosts():
    with pytest.raises(ConfigError, match="127.0.0.1"):
        zenoh_config(ZenohOptions(connect=("tcp/10.0.0.1:7447",)))
    with pytest.raises(ConfigError, match="--connect"):
        zenoh_config(ZenohOptions(preset="multi-host"))
    conf = zenoh_config(ZenohOptions(connect=("tcp/127.0.0.1:1",)))
    assert "false" in conf.get_json("scouting/multicast/enabled")


def test_an_unknown_mpc_solver_is_refused_by_the_settings_and_by_mc_demo_before_it_starts(tmp_path, capsys):
    from ground_station.operations.demo import main
    bad = tmp_path / "settings.yaml"
    bad.write_text("control: {solver: cvxpy}\n")
    with pytest.raises(ConfigError, match="control.solver: 'cvxpy' is not one of daqp, osqp"):
        load_settings(bad)
    assert load_settings(None).control.solver == "daqp"
    assert main(["--config", str(bad), "--out", str(tmp_path / "run"), "--capture-images", "off"]) == 2
    assert "control.solver" in capsys.readouterr().err
    assert not (tmp_path / "run" / "truth.csv").exists(), "nothing was flown"
