"""PX4 conventions on MAVLink shared by the simulated autopilot and the agents:
custom modes, SET_POSITION_TARGET type masks, port numbering of SITL instances."""
from __future__ import annotations

import numpy as np

MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode = main << 16 | sub << 24."""
    return (main << 16) | (sub << 24)


OFFBOARD = custom_mode(MAIN["OFFBOARD"])
POSCTL = custom_mode(MAIN["POSCTL"])
HOLD = custom_mode(MAIN["AUTO"], AUTO_SUB["LOITER"])
LAND = custom_mode(MAIN["AUTO"], AUTO_SUB["LAND"])
TAKEOFF = custom_mode(MAIN["AUTO"], AUTO_SUB["TAKEOFF"])
RTL = custom_mode(MAIN["AUTO"], AUTO_SUB["RTL"])
MODE_NAMES = {OFFBOARD: "OFFBOARD", POSCTL: "POSCTL", HOLD: "HOLD", LAND: "LAND", TAKEOFF: "TAKEOFF",
              RTL: "RTL"}


def mode_name(custom: int) -> str:
    return MODE_NAMES.get(custom, f"0x{custom:08x}")


# SET_POSITION_TARGET_LOCAL_NED type_mask bits: a set bit means "ignore"
IGNORE_POS = 0x7
IGNORE_VEL = 0x38
IGNORE_ACC = 0x1C0
FORCE = 0x200
IGNORE_YAW = 0x400
IGNORE_YAW_RATE = 0x800
VELOCITY_YAW = 0x09C7          # what MAVSDK sends for velocity + yaw
VELOCITY_ONLY = 0x0DC7         # pymavlink/ArduPilot style velocity-only

FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8
FRAME_BODY_FRD = 12

COMPONENT_AUTOPILOT = 1
COMPONENT_CAMERA = 100


def offboard_port(instance: int, offset: int = 0) -> int:
    """UDP port where SITL instance i sends its offboard/API link (the client listens)."""
    return 14540 + instance + offset


def autopilot_port(instance: int, offset: int = 0) -> int:
    """Local port of instance i's offboard link (it listens there too)."""
    return 14580 + instance + offset


def gcs_port(offset: int = 0) -> int:
    return 14550 + offset


def autopilot_gcs_port(instance: int, offset: int = 0) -> int:
    return 18570 + instance + offset

# The common clock (SYSTEM_TIME, GNSS time on a vehicle): processes carry seconds since this epoch,
# 2026-01-01T00:00:00Z. The simulator's SYSTEM_TIME is this epoch plus its world time.
COMMON_EPOCH_UNIX_S = 1_767_225_600


# PX4's automatic landing descent (the defaults of the simulated autopilot's parameters)
MPC_Z_V_AUTO_DN, MPC_LAND_SPEED, MPC_LAND_ALT1, MPC_LAND_ALT2 = 1.5, 1.0, 10.0, 5.0


def land_descent_m_s(height_m: float, auto_dn: float = MPC_Z_V_AUTO_DN, land_speed: float = MPC_LAND_SPEED,
                     alt1_m: float = MPC_LAND_ALT1, alt2_m: float = MPC_LAND_ALT2) -> float:
    """A landing's descent rate at ``height_m`` above home, as PX4 flies it: MPC_Z_V_AUTO_DN
    above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2, in proportion between."""
    if height_m >= alt1_m:
        return auto_dn
    if height_m <= alt2_m or alt1_m <= alt2_m:
        return land_speed
    return land_speed + (auto_dn - land_speed) * (height_m - alt2_m) / (alt1_m - alt2_m)


def landing_profile(height_m: float, pieces: int = 4) -> list[tuple[float, float]]:
    """The descent from ``height_m`` as (seconds, descent rate) pieces, top down: at
    MPC_Z_V_AUTO_DN to MPC_LAND_ALT1, the blend cut into ``pieces``, MPC_LAND_SPEED to the ground."""
    edges = [max(height_m, 0.0), *(float(h) for h in np.linspace(MPC_LAND_ALT1, MPC_LAND_ALT2, pieces + 1)), 0.0]
    out = []
    for top, bottom in zip(edges[:-1], edges[1:]):
        top, bottom = min(top, height_m), min(bottom, height_m)
        if top > bottom:
            rate = land_descent_m_s(0.5 * (top + bottom))
            out.append(((top - bottom) / rate, rate))
    return out


def landing_time_s(height_m: float) -> float:
    return sum(t for t, _ in landing_profile(height_m, pieces=16))
