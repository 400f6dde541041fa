"""The simulated autopilot's parameters, as PX4 names, types and bounds them.

Every parameter here is one the autopilot obeys (docs/mavlink.md lists what each
does). Values are held as PX4 holds them: REAL32 or INT32; on the wire an INT32
travels byte-wise in PARAM_VALUE's float field, as PX4 sends it
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE). mc-sim options and scene keys that
set the same things are the parameters' defaults (:func:`defaults_from`).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from protocol import px4

REAL32, INT32 = mav.MAV_PARAM_TYPE_REAL32, mav.MAV_PARAM_TYPE_INT32

# offboard-loss and geofence actions, PX4's numbering (COM_OBL_RC_ACT, GF_ACTION)
OBL_HOLD, OBL_RETURN, OBL_LAND = 5, 3, 4
GF_NONE, GF_WARNING, GF_HOLD, GF_RETURN, GF_LAND = 0, 1, 2, 3, 5
BAT_WARN, BAT_LAND, BAT_RETURN = 0, 2, 3       # COM_LOW_BAT_ACT: warn only; land; return (land at emergency)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    kind: int                 # REAL32 or INT32
    default: float
    lo: float
    hi: float
    unit: str
    meaning: str
    choices: tuple[int, ...] = ()


SPECS = (
    ParamSpec("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "s", "offboard setpoints lost for this long: failsafe"),
    ParamSpec("COM_OBL_RC_ACT", INT32, OBL_HOLD, 0, 7, "", "offboard-loss failsafe: 3 return, 4 land, 5 hold",
              (OBL_RETURN, OBL_LAND, OBL_HOLD)),
    ParamSpec("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 200.0, "m", "takeoff altitude above home when none is given"),
    ParamSpec("MPC_XY_VEL_MAX", REAL32, 5.0, 0.0, 20.0, "m/s", "largest horizontal velocity commanded"),
    ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.5, 8.0, "m/s", "largest climb rate commanded"),
    ParamSpec("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.5, 4.0, "m/s", "largest descent rate commanded"),
    ParamSpec("MPC_TKO_SPEED", REAL32, 3.0, 1.0, 5.0, "m/s", "climb rate of a takeoff"),
    ParamSpec("MPC_LAND_SPEED", REAL32, px4.MPC_LAND_SPEED, 0.6, 4.0, "m/s", "descent rate of a landing's last metres"),
    ParamSpec("MPC_Z_V_AUTO_DN", REAL32, px4.MPC_Z_V_AUTO_DN, 0.5, 4.0, "m/s", "descent rate of a landing, higher up"),
    ParamSpec("MPC_LAND_ALT1", REAL32, px4.MPC_LAND_ALT1, 0.0, 122.0, "m",
              "a landing slows from MPC_Z_V_AUTO_DN below this height"),
    ParamSpec("MPC_LAND_ALT2", REAL32, px4.MPC_LAND_ALT2, 0.0, 122.0, "m",
              "... to MPC_LAND_SPEED at this height and below"),
    ParamSpec("MPC_XY_CRUISE", REAL32, 5.0, 3.0, 20.0, "m/s", "horizontal speed of a return"),
    ParamSpec("MPC_YAWRAUTO_MAX", REAL32, 45.0, 5.0, 360.0, "deg/s", "largest yaw rate"),
    ParamSpec("RTL_RETURN_ALT", REAL32, 30.0, 0.0, 150.0, "m", "a return climbs to at least this above home"),
    ParamSpec("GF_ACTION", INT32, GF_HOLD, 0, 5, "", "geofence breach: 0 none, 1 warning, 2 hold, 3 return, 5 land",
              (GF_NONE, GF_WARNING, GF_HOLD, GF_RETURN, GF_LAND)),
    ParamSpec("GF_MAX_HOR_DIST", REAL32, 0.0, 0.0, 10000.0, "m", "geofence: horizontal distance from home (0: off)"),
    ParamSpec("GF_MAX_VER_DIST", REAL32, 0.0, 0.0, 1000.0, "m", "geofence: height above home (0: off)"),
    ParamSpec("BAT_LOW_THR", REAL32, 0.15, 0.12, 0.5, "", "battery low below this charge: a warning"),
    ParamSpec("BAT_CRIT_THR", REAL32, 0.07, 0.05, 0.25, "", "battery critical below this charge: COM_LOW_BAT_ACT"),
    ParamSpec("BAT_EMERGEN_THR", REAL32, 0.05, 0.03, 0.1, "", "battery emergency below this charge: land"),
    ParamSpec("COM_LOW_BAT_ACT", INT32, BAT_RETURN, 0, 3, "",
              "battery failsafe: 0 warning, 2 land at critical, 3 return at critical and land at emergency",
              (BAT_WARN, BAT_LAND, BAT_RETURN)),
    ParamSpec("COM_DISARM_LAND", REAL32, 1.0, -1.0, 20.0, "s", "disarm this long after landing (negative: never)"),
    ParamSpec("MAV_SYS_ID", INT32, 1, 1, 250, "", "MAVLink system id (takes effect at the next boot)"),
)
BY_NAME = {s.name: s for s in SPECS}


class ParamError(ValueError):
    """A parameter that does not exist or a value it does not take."""


class Parameters:
    """One autopilot's parameter values, in SPECS order (the PARAM_VALUE indices)."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._values = {s.name: s.default for s in SPECS}
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(SPECS)

    def index(self, name: str) -> int:
        return list(BY_NAME).index(name)

    def spec_at(self, index: int) -> ParamSpec | None:
        return SPECS[index] if 0 <= index < len(SPECS) else None

    def set(self, name: str, value: float) -> float:
        """Set ``name``; ParamError (nothing changed) for an unknown name or a value it
        does not take. Returns the value as stored."""
        spec = BY_NAME.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name}")
        if not math.isfinite(value) or not spec.lo <= value <= spec.hi:
            raise ParamError(f"{name}: {value:g} outside [{spec.lo:g}, {spec.hi:g}] {spec.unit}".rstrip())
        if spec.kind == INT32:
            if value != int(value) or (spec.choices and int(value) not in spec.choices):
                allowed = ", ".join(map(str, spec.choices)) if spec.choices else "whole numbers"
                raise ParamError(f"{name}: {value:g} is not one of {allowed}")
            value = int(value)
        self._values[name] = float(value)
        return float(value)


def wire_value(spec: ParamSpec, value: float) -> float:
    """PARAM_VALUE's float field: a REAL32 as it is, an INT32's bytes (PX4's byte-wise encoding)."""
    if spec.kind == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def from_wire(kind: int, raw: float) -> float:
    """The value a PARAM_SET carries, by the type it says."""
    if kind == INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def parse_assignments(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings (mc-sim --param) into overrides; ParamError names the bad one."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in BY_NAME:
            raise ParamError(f"--param {item!r}: expected NAME=VALUE with NAME one of {', '.join(BY_NAME)}")
        try:
            out[name] = float(text)
        except ValueError:
            raise ParamError(f"--param {item!r}: {text!r} is not a number") from None
    return out
