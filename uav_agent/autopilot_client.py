"""The agent's MAVLink client of its own autopilot (pymavlink, MAVLink 2).

Commands are sent without blocking and retried like MAVSDK does (4 times at 0.5 s);
their results arrive through :meth:`AutopilotClient.poll`, which also keeps the
latest telemetry. Time is the autopilot's time_boot_ms.
"""
from __future__ import annotations

import logging
import math
import os
import time
from collections import Counter, deque
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from protocol import px4  # noqa: E402
from protocol.errors import LinkError  # noqa: E402
from protocol.mavlink_signing import enable_signing  # noqa: E402
from protocol.scene import Origin  # noqa: E402

log = logging.getLogger(__name__)
MAX_POSITION_M = 1e5
MAX_SPEED_M_S = 100.0


def _plausible(values, bound: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in values)


def _plausible_geodetic(lat_e7: int, lon_e7: int, alt_mm: int) -> bool:
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000 and -1_000_000 < alt_mm < 20_000_000


ONBOARD_COMPUTER = 191
RETRY_S, RETRIES = 0.5, 4
IN_AIR = (mav.MAV_LANDED_STATE_IN_AIR, mav.MAV_LANDED_STATE_TAKEOFF, mav.MAV_LANDED_STATE_LANDING)
UP_BY_HEIGHT_M = 1.0           # in the air this high above home, while the land detector has not said


def airborne(landed_state: int, above_home_m: float) -> bool:
    """In the air by the autopilot's land detector (EXTENDED_SYS_STATE); by the height only
    until it has said: a GNSS altitude wanders by metres on the ground, and taken as a
    climb it kept a UAV from arming for its next sortie."""
    if landed_state == mav.MAV_LANDED_STATE_UNDEFINED:
        return above_home_m > UP_BY_HEIGHT_M
    return landed_state in IN_AIR


@dataclass
class Telemetry:
    t_s: float
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float


@dataclass
class PendingCommand:
    params: tuple[float, ...]
    sent_wall: float
    tries: int


class AutopilotClient:
    def __init__(self, url: str, target_system: int, source_system: int | None = None,
                 link_timeout_s: float = 1.5, signing_key: bytes | None = None) -> None:
        self.target = target_system
        self.conn = mavutil.mavlink_connection(url, source_system=source_system or 200 + target_system,
                                               source_component=ONBOARD_COMPUTER, dialect="common")
        if signing_key:
            enable_signing(self.conn.mav, signing_key)
        self.link_timeout_s = link_timeout_s
        self.heartbeat_wall: float | None = None
        self.heartbeat_t_s = 0.0
        self.message_wall = 0.0
        self.mode = 0
        self.armed = False
        self.landed_state = mav.MAV_LANDED_STATE_UNDEFINED
        self.battery_pct = -1.0                             # BATTERY_STATUS (-1: not heard)
        self.battery_state = mav.MAV_BATTERY_CHARGE_STATE_UNDEFINED
        self.battery_left_s = -1.0                          # flight time left at the present power (-1: unknown)
        self.position: Telemetry | None = None
        self.rejected: Counter[str] = Counter()
        self.attitude_rad = (0.0, 0.0, 0.0)
        self.attitude_t_s = 0.0
        self.results: dict[int, int] = {}
        self.pending: dict[int, PendingCommand] = {}
        self.captured: deque = deque(maxlen=100)
        self.statustext: deque[str] = deque(maxlen=100)
        self.ekf_origin: Origin | None = None               # GPS_GLOBAL_ORIGIN
        self.home: Origin | None = None                     # HOME_POSITION, geodetic
        self.home_local_ned_m: tuple[float, float, float] | None = None   # and in the local frame
        self.system_time: tuple[int, int] | None = None     # SYSTEM_TIME: (time_unix_usec, time_boot_ms)
        self.timesync_rtt_s: float | None = None            # TIMESYNC: round trip to the autopilot
        self.timesync_boot_minus_mono_ns: int | None = None  # its boot clock minus this host's monotonic one
        self.gnss_h_acc_m = math.nan                        # GPS_RAW_INT: the receiver's stated accuracy
        self.gnss_fix_type = mav.GPS_FIX_TYPE_NO_GPS

    @property
    def battery_low(self) -> bool:
        """The autopilot's battery warning: low, critical or emergency."""
        return self.battery_state in (mav.MAV_BATTERY_CHARGE_STATE_LOW, mav.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                                      mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY)

    @property
    def battery_critical(self) -> bool:
        """Critical or worse: the autopilot's own failsafe is taking the vehicle home or down."""
        return self.battery_state in (mav.MAV_BATTERY_CHARGE_STATE_CRITICAL, mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY)

    # ------------------------------------------------------------ link
    @property
    def link_ok(self) -> bool:
        """A heartbeat within the timeout of autopilot time, and some message within
        the timeout of wall time (in lockstep the autopilot's clock may stall)."""
        if self.heartbeat_wall is None or time.monotonic() - self.message_wall > self.link_timeout_s:
            return False
        now = self.position.t_s if self.position else self.heartbeat_t_s
        return now - self.heartbeat_t_s < self.link_timeout_s

    def wait_heartbeat(self, timeout_s: float, stop=None) -> None:
        deadline = time.monotonic() + timeout_s
        while self.heartbeat_wall is None:
            if time.monotonic() > deadline or (stop is not None and stop.is_set()):
                raise LinkError(f"no HEARTBEAT from system {self.target} within {timeout_s:.0f} s")
            self.poll(0.2)

    def poll(self, timeout_s: float):
        """Receive one message (or none within ``timeout_s``; 0: only one already
        waiting), update the state, retry pending commands; returns the message."""
        msg = (self.conn.recv_match(blocking=True, timeout=timeout_s) if timeout_s > 0
               else self.conn.recv_match(blocking=False))
        self._retry()
        if msg is None or msg.get_srcSystem() != self.target:
            return None
        kind = msg.get_type()
        self.message_wall = time.monotonic()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == px4.COMPONENT_AUTOPILOT:
            self.heartbeat_wall = time.monotonic()
            self.heartbeat_t_s = self.position.t_s if self.position else 0.0
            self.mode = msg.custom_mode
            self.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "LOCAL_POSITION_NED":
            values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if not _plausible(values[:3], MAX_POSITION_M) or not _plausible(values[3:], MAX_SPEED_M_S):
                return self._reject(kind, values)
            self.position = Telemetry(msg.time_boot_ms / 1000.0, *values)
        elif kind == "ATTITUDE":
            if not _plausible((msg.roll, msg.pitch, msg.yaw), 2 * math.pi):
                return self._reject(kind, (msg.roll, msg.pitch, msg.yaw))
            self.attitude_rad = (msg.roll, msg.pitch, msg.yaw)
            self.attitude_t_s = msg.time_boot_ms / 1000.0
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "BATTERY_STATUS":
            if -1 <= msg.battery_remaining <= 100:
                self.battery_pct, self.battery_state = float(msg.battery_remaining), msg.charge_state
                self.battery_left_s = float(msg.time_remaining) if 0 < msg.time_remaining < 10 ** 6 else -1.0
        elif kind == "GPS_RAW_INT":
            self.gnss_fix_type = msg.fix_type
            self.gnss_h_acc_m = msg.h_acc / 1000.0 if 0 < msg.h_acc < 10 ** 6 else math.nan
        elif kind == "GPS_GLOBAL_ORIGIN":
            if _plausible_geodetic(msg.latitude, msg.longitude, msg.altitude):
                self.ekf_origin = Origin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "HOME_POSITION":
            if _plausible_geodetic(msg.latitude, msg.longitude, msg.altitude) and _plausible(
                    (msg.x, msg.y, msg.z), MAX_POSITION_M):
                self.home = Origin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
                self.home_local_ned_m = (msg.x, msg.y, msg.z)
        elif kind == "SYSTEM_TIME":
            if msg.time_unix_usec > 0:
                self.system_time = (msg.time_unix_usec, msg.time_boot_ms)
        elif kind == "TIMESYNC" and msg.tc1 != 0:
            now = time.monotonic_ns()
            if 0 < now - msg.ts1 < 10 ** 10:                  # an answer to one of ours, within 10 s
                self.timesync_rtt_s = (now - msg.ts1) * 1e-9
                self.timesync_boot_minus_mono_ns = msg.tc1 - (msg.ts1 + now) // 2
        elif kind == "COMMAND_ACK":
            if msg.result != mav.MAV_RESULT_IN_PROGRESS:
                self.pending.pop(msg.command, None)
                self.results[msg.command] = msg.result
        elif kind == "CAMERA_IMAGE_CAPTURED":
            self.captured.append(msg)
        elif kind == "STATUSTEXT":
            self.statustext.append(msg.text)
            log.info("autopilot %d: %s", self.target, msg.text)
        return msg

    def _reject(self, kind: str, values) -> None:
        """Telemetry no controller should see (NaN, absurd): dropped and counted."""
        self.rejected[kind] += 1
        if self.rejected[kind] in (1, 10, 100, 1000):
            log.warning("autopilot %d: dropped %s %s (%d so far)", self.target, kind, values, self.rejected[kind])
        return None

    # ------------------------------------------------------------ commands
    def drain(self) -> int:
        """Take every message already waiting (after a freeze, a backlog of
        telemetry: the newest sample wins); how many."""
        count = 0
        while self.poll(0.0) is not None:
            count += 1
        return count

    def send_command(self, command: int, *params: float) -> None:
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        self.results.pop(command, None)
        self.pending[command] = PendingCommand(p, time.monotonic(), 1)
        self._send_command(command, p, 0)

    def _send_command(self, command: int, p: tuple[float, ...], confirmation: int) -> None:
        self.conn.mav.command_long_send(self.target, px4.COMPONENT_AUTOPILOT, command, confirmation, *p)

    def _retry(self) -> None:
        now = time.monotonic()
        for command, pc in list(self.pending.items()):
            if now - pc.sent_wall < RETRY_S:
                continue
            if pc.tries >= RETRIES:
                self.pending.pop(command)
                self.results[command] = -1            # no answer
                continue
            pc.tries += 1
            pc.sent_wall = now
            self._send_command(command, pc.params, pc.tries - 1)

    def result(self, command: int) -> int | None:
        """MAV_RESULT of the last ``command`` sent, -1 for no answer, None while waiting."""
        return self.results.get(command)

    def command(self, command: int, *params: float, timeout_s: float = 3.0) -> int:
        """Send and wait for the result (for scripts and tests)."""
        self.send_command(command, *params)
        deadline = time.monotonic() + timeout_s
        while self.result(command) is None and time.monotonic() < deadline:
            self.poll(0.05)
        return self.result(command) if self.result(command) is not None else -1

    def arm(self) -> None:
        self.send_command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def takeoff(self, altitude_amsl_m: float) -> None:
        self.send_command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_amsl_m)

    def set_mode(self, custom: int) -> None:
        main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
        self.send_command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def land(self) -> None:
        self.send_command(mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def capture(self, sequence: int, at_boot_s: float | None = None) -> None:
        """MAV_CMD_IMAGE_START_CAPTURE, one image with the given sequence number: now, or
        at ``at_boot_s`` on the vehicle's boot clock (params 5 and 6: whole seconds and
        milliseconds; docs/mavlink.md)."""
        whole_s, ms = (0.0, 0.0) if at_boot_s is None else divmod(round(at_boot_s * 1000.0), 1000)
        self.send_command(mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, sequence, whole_s, ms)

    def cancel_captures(self) -> None:
        """MAV_CMD_IMAGE_STOP_CAPTURE: the timed captures not yet taken are called off."""
        self.send_command(mav.MAV_CMD_IMAGE_STOP_CAPTURE, 0)

    def point_gimbal(self, pitch_deg: float) -> None:
        """MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: the capture camera's pitch (negative down),
        heading with the vehicle (yaw NaN), the gimbal's own stabilisation on."""
        self.send_command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, pitch_deg, math.nan, math.nan, math.nan, 0, 0, 0)

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET of a REAL32 parameter (the answer, PARAM_VALUE, is not awaited)."""
        self.conn.mav.param_set_send(self.target, px4.COMPONENT_AUTOPILOT, name.encode(), float(value),
                                     mav.MAV_PARAM_TYPE_REAL32)

    def request_message(self, msg_id: int) -> None:
        self.send_command(mav.MAV_CMD_REQUEST_MESSAGE, msg_id)

    def timesync(self) -> None:
        """TIMESYNC request (tc1 = 0): the answer gives the round trip and the autopilot's boot clock."""
        self.conn.mav.timesync_send(0, time.monotonic_ns())

    def set_interval(self, msg_id: int, period_s: float) -> None:
        self.send_command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, period_s * 1e6)

    def send_velocity(self, t_s: float, vn: float, ve: float, vd: float, yaw_rad: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: velocity plus yaw (MAVSDK's type mask)."""
        if not all(math.isfinite(v) for v in (vn, ve, vd, yaw_rad)):
            raise ValueError("refusing to send a non-finite setpoint")
        self.conn.mav.set_position_target_local_ned_send(
            int(t_s * 1000) & 0xFFFFFFFF, self.target, px4.COMPONENT_AUTOPILOT, px4.FRAME_LOCAL_NED,
            px4.VELOCITY_YAW, 0, 0, 0, vn, ve, vd, 0, 0, 0, yaw_rad, 0)

    def close(self) -> None:
        self.conn.close()
