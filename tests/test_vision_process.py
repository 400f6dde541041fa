"""uav_agent/vision_process.py's command line: a vision process reaches the bus where its
agent does, with the agent's fleet, settings and log level."""
import pytest

from protocol.shell import helper_options
from uav_agent.cli import build_parser as agent_parser
from uav_agent.vision_process import build_parser as vision_parser

pytestmark = pytest.mark.unit


def _vision_args(agent_argv):
    agent = agent_parser().parse_args(["--id", "2", "--role", "follower", *agent_argv])
    return vision_parser().parse_args(["--id", "2", "--role", "follower", "--peer", "1", "--parent", "7",
                                       *helper_options(agent)])


def test_the_vision_gets_the_agents_fleet_settings_and_endpoints():
    v = _vision_args(["--fleet", "f1", "--config", "s.yaml", "--zenoh-config", "z.json5", "--log-level", "DEBUG",
                      "--connect", "tcp/127.0.0.1:7000", "--connect", "tcp/127.0.0.1:7001", "--duration", "5"])
    assert (v.fleet, v.config, v.zenoh_config, v.log_level) == ("f1", "s.yaml", "z.json5", "DEBUG")
    assert v.connect == ["tcp/127.0.0.1:7000", "tcp/127.0.0.1:7001"] and v.listen == []
    assert v.duration is None, "it ends with its agent, not by a clock of its own"


def test_the_vision_of_a_listening_agent_connects_to_it_and_never_runs_a_router():
    v = _vision_args(["--listen", "tcp/127.0.0.1:7100", "--mode", "peer"])
    assert v.connect == ["tcp/127.0.0.1:7100"] and v.listen == [] and v.mode == "peer"
    assert _vision_args(["--mode", "router", "--listen", "tcp/127.0.0.1:7200"]).mode is None
