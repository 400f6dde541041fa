"""No Docker engine runs here: check that compose.yaml parses and that every
service runs an installed entry point with arguments its parser accepts."""
from importlib.metadata import entry_points
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent


def parsers():
    import argparse

    from ground_station.operations.cli import build_parser as gs
    from protocol.router import main as _router  # noqa: F401
    from protocol.shell import add_common_options
    from simulator.cli import build_parser as sim
    from uav_agent.cli import build_parser as agent
    router = argparse.ArgumentParser(prog="mc-router")
    add_common_options(router)
    return {"mc-gs": gs(), "mc-sim": sim(), "mc-agent": agent(), "mc-router": router}


def test_compose_services_run_installed_entry_points_with_valid_arguments():
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    scripts = {e.name for e in entry_points(group="console_scripts")}
    ps = parsers()
    assert set(compose["services"]) >= {"router", "sim", "leader", "follower", "gs"}
    for name, svc in compose["services"].items():
        cmd = svc["command"]
        assert cmd[0] in scripts, f"{name}: {cmd[0]} is not an installed entry point"
        try:
            ps[cmd[0]].parse_args(cmd[1:])
        except SystemExit as exc:
            pytest.fail(f"{name}: invalid arguments {cmd[1:]} ({exc})")
        for arg in cmd:
            if arg.startswith("scenes/"):
                assert (ROOT / arg).exists()
        if "--rt-priority" in cmd:                    # a container's user gets the real-time class by its limit
            wanted = int(cmd[cmd.index("--rt-priority") + 1])
            assert svc.get("ulimits", {}).get("rtprio", 0) >= wanted, f"{name}: an rtprio limit of {wanted}"


def test_dockerfile_installs_the_package_and_copies_every_top_level_package():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    for pkg in ("protocol", "ground_station", "uav_agent", "simulator", "scenes"):
        assert f"COPY {pkg} {pkg}" in text
    assert "pip install" in text
