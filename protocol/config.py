"""One typed configuration for every process, with its defaults in one place.

Values come from the defaults below, then an optional YAML file (``--config``), then
command-line options. A file may set any subset of keys; an unknown key is an error.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from .errors import ConfigError

MPC_SOLVERS = ("daqp", "osqp")


@dataclass(frozen=True)
class ControlSettings:
    period_s: float = 0.05            # MPC period; the autopilot's LOCAL_POSITION_NED rate
    horizon: int = 40                 # MPC prediction horizon h (steps)
    speed_max_m_s: float = 5.0        # paper Fig. 9 limits
    accel_max_m_s2: float = 1.5
    yaw_rate_max_deg_s: float = 45.0
    weight_position: float = 3.0
    weight_input: float = 0.05
    weight_input_rate: float = 3.0
    stale_prediction_periods: float = 20.0
    solver: str = "daqp"              # the MPC's QP solver: daqp (condensed) | osqp (sparse)

    def __post_init__(self) -> None:
        if self.solver not in MPC_SOLVERS:
            raise ConfigError(f"control.solver: {self.solver!r} is not one of {', '.join(MPC_SOLVERS)}")
    model_file: str = ""              # identified model (mc-sim identify); "" = shipped one


@dataclass(frozen=True)
class MissionSettings:
    capture_position_tol_m: float = 0.2   # paper V-B: T_pos
    capture_speed_tol_m_s: float = 0.1    # T_vel
    capture_position_margin_m: float = 0.05   # the agents' estimates must be this far inside T_pos
    capture_speed_margin_m_s: float = 0.015   # ... and T_vel, so that the true state is inside too
    capture_hold_s: float = 2.0
    capture_lead_s: float = 0.15          # capture moment agreed this far ahead
    timed_capture: bool = True            # the camera takes the instant with its command (docs/mavlink.md)
    heading_tol_deg: float = 5.0
    takeoff_timeout_s: float = 120.0
    link_timeout_s: float = 1.5           # no heartbeat for this long: stop commanding
    on_complete: str = "land"             # land | hold
    status_period_s: float = 0.5


@dataclass(frozen=True)
class BusSettings:
    lease_ms: int = 10_000                # zenoh lease: how fast a hung peer is declared dead
    queue_size: int = 1024                # messages waiting for a process's own thread
    user: str = ""                        # zenoh usrpwd authentication (docs/security.md)
    password_file: str = ""
    tls_ca_file: str = ""                 # zenoh over TLS (tls/ endpoints): the fleet's CA certificate
    tls_cert_file: str = ""               # this process's certificate and key (mutual TLS)
    tls_key_file: str = ""


@dataclass(frozen=True)
class MavlinkSettings:
    signing_key_file: str = ""            # 64 hex digits (mc-gs keygen); "" = unsigned MAVLink


@dataclass(frozen=True)
class LiveViewSettings:
    tokens_file: str = ""                 # the page's bearer tokens (mc-gs secure-fleet); "" = loopback only
    tls_cert_file: str = ""               # HTTPS, needed beyond loopback
    tls_key_file: str = ""
    push_hz: float = 10.0                 # frames pushed to each page per second


@dataclass(frozen=True)
class Settings:
    fleet: str = "default"
    control: ControlSettings = field(default_factory=ControlSettings)
    mission: MissionSettings = field(default_factory=MissionSettings)
    bus: BusSettings = field(default_factory=BusSettings)
    mavlink: MavlinkSettings = field(default_factory=MavlinkSettings)
    live_view: LiveViewSettings = field(default_factory=LiveViewSettings)


def load_settings(path: str | Path | None = None, **overrides: Any) -> Settings:
    """Defaults, then the YAML file at ``path``, then ``overrides`` (dotted keys with '__')."""
    data: dict[str, Any] = {}
    if path:
        try:
            loaded = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config {path}: {exc}") from None
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(f"config {path}: expected a mapping at the top level")
        data = loaded or {}
    for key, value in overrides.items():
        if value is None:
            continue
        node = data
        *parents, last = key.split("__")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return _build(Settings, data, "")


def _build(cls: type, data: dict[str, Any], prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'config'}: expected a mapping")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise ConfigError(f"{prefix}{key}: unknown key (known: {', '.join(sorted(names))})")
    values = {}
    for name in names & data.keys():
        kind = hints[name]
        value = data[name]
        if dataclasses.is_dataclass(kind):
            values[name] = _build(kind, value, f"{prefix}{name}.")
        else:
            values[name] = _coerce(f"{prefix}{name}", kind, value)
    return cls(**values)


def _coerce(key: str, kind: type, value: Any):
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind is str and isinstance(value, str):
        return value
    if kind is bool and isinstance(value, bool):
        return value
    raise ConfigError(f"{key}: expected {kind.__name__}, got {value!r}")
