"""A simulated PX4-like autopilot for one vehicle, speaking MAVLink 2 (design.md).

It turns what arrives on its links (commands, setpoints) into a velocity and yaw
command for the vehicle's inner loops, and streams telemetry on each link at the
rates clients ask for. Everything is in simulation time.
"""
from __future__ import annotations

import logging
import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mav

from protocol import px4
from protocol.geodesy import PX4_SITL_HOME, to_geodetic
from protocol.scene import Origin

from .mavlink_link import UdpLink
from .mission_store import MissionStore
from .parameters import (BAT_LAND, BAT_RETURN, BY_NAME, GF_HOLD, GF_LAND, GF_NONE, GF_RETURN, GF_WARNING, OBL_LAND,
                         OBL_RETURN, ParamError, Parameters, from_wire, wire_value)

log = logging.getLogger(__name__)
SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_PREARM_CHECK)
GEOFENCE = mav.MAV_SYS_STATUS_GEOFENCE
BATTERY = mav.MAV_SYS_STATUS_SENSOR_BATTERY
BAT_OK, BAT_LOW, BAT_CRITICAL, BAT_EMERGENCY = 0, 1, 2, 3     # PX4's battery warnings
CHARGE_STATE = (mav.MAV_BATTERY_CHARGE_STATE_OK, mav.MAV_BATTERY_CHARGE_STATE_LOW,
                mav.MAV_BATTERY_CHARGE_STATE_CRITICAL, mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10     # MAVLink FTP: no files here (parameters come by PARAM_*)
DEFAULT_INTERVALS_S = {
    "offboard": {0: 1.0, 1: 1.0, 2: 1.0, 245: 1.0, 32: 0.05, 30: 0.05, 33: 0.2, 24: 1.0, 242: 2.0, 147: 1.0},
    "gcs": {0: 1.0, 1: 1.0, 2: 1.0, 245: 1.0, 32: 0.25, 30: 0.1, 33: 0.25, 24: 1.0, 242: 2.0, 49: 10.0, 147: 1.0},
}
MAX_CAPTURE_AHEAD_S = 60.0     # a timed capture further ahead is refused (a clock mixed up)
FASTEST_STREAM_S = min(DEFAULT_INTERVALS_S["offboard"].values())     # the control loop's telemetry


@dataclass(frozen=True)
class AutopilotSettings:
    """What is not a PX4 parameter (those are :mod:`parameters`, set with ``params``)."""
    params: tuple[tuple[str, float], ...] = ()     # (name, value): the parameters' values at boot
    offboard_min_stream_s: float = 1.0       # setpoints must stream this long before OFFBOARD
    offboard_max_gap_s: float = 0.5          # the stream must stay above 2 Hz
    hold_gain_1_s: float = 1.0
    home_reached_m: float = 1.0              # a return is over its home within this
    speed_absurd_m_s: float = 30.0           # setpoints above this are rejected
    position_absurd_m: float = 1e5
    gnss_h_acc_m: float = 1.4                # the receiver's stated accuracy (GPS_RAW_INT h_acc, v_acc) ...
    gnss_v_acc_m: float = 0.7
    gnss_fix_type: int = mav.GPS_FIX_TYPE_3D_FIX     # ... and fix (GPS_FIX_TYPE_RTK_FIXED with corrections)


@dataclass
class VehicleView:
    """What the autopilot sees of its vehicle at time ``t_s`` (its estimates)."""
    t_s: float
    pos: np.ndarray
    vel: np.ndarray
    att: np.ndarray           # roll, pitch, yaw (rad)
    rates: np.ndarray
    on_ground: bool
    battery_charge: float = 1.0      # the pack's remaining charge (fraction)
    battery_v: float = 16.8
    battery_a: float = 0.0
    battery_used_mah: float = 0.0
    battery_left_s: float = 0.0      # at the power drawn now


@dataclass
class Setpoint:
    t_s: float
    position: np.ndarray | None
    velocity: np.ndarray | None
    yaw: float | None
    yaw_rate: float | None


@dataclass
class Capture:
    t_s: float
    sequence: int
    gimbal_pitch_deg: float = 0.0


class Autopilot:
    """One vehicle's autopilot: modes, arming, setpoints, failsafes and telemetry."""

    def __init__(self, sysid: int, links: list[UdpLink], cfg: AutopilotSettings,
                 on_capture: Callable[[Capture], None] | None = None, origin: Origin = PX4_SITL_HOME,
                 boot_s: float = 0.0) -> None:
        """``origin``: its EKF origin, where it stood at boot (LOCAL_POSITION_NED is relative
        to it); ``boot_s``: the world time it booted at (``time_boot_ms`` counts from it)."""
        self.sysid = sysid
        self.origin, self.boot_s = origin, boot_s
        self.links = links
        self.cfg = cfg
        self.on_capture = on_capture or (lambda c: None)
        self.armed = False
        self.mode = px4.HOLD
        self.params = Parameters({**dict(cfg.params), "MAV_SYS_ID": sysid})
        self.missions = MissionStore()
        self.hold_pos: np.ndarray | None = None
        self.home_pos = np.zeros(3)              # where it booted, then where it armed (as PX4 sets it)
        self.fence_breached = False
        self.setpoint: Setpoint | None = None
        self.stream_start_s: float | None = None
        self.setpoints_received = 0
        self.yaw_sp: float | None = None
        self.rejected: Counter[str] = Counter()
        self.landed_since_s: float | None = None
        self.capture_index = 0
        self.gimbal_pitch_deg = 0.0          # the capture camera's, held level in roll by its gimbal
        self.battery_warning = BAT_OK
        self._last_view_t = 0.0
        self._intervals = {link.name: dict(DEFAULT_INTERVALS_S.get(link.name, DEFAULT_INTERVALS_S["gcs"]))
                           for link in links}
        self._next_due: dict[tuple[str, int], float] = {}
        self._soonest: dict[str, float] = {}          # per link: when its first stream is due next
        self.stream_phase_s = 0.0                # every stream's instants, past the world clock's multiples
        self._pending: list[tuple[UdpLink, object]] = []
        self._timed: dict[int, tuple[float, UdpLink]] = {}     # sequence: (world time it fires at, link)
        self._fired: deque[tuple[int, float]] = deque(maxlen=16)   # timed captures done (a retry fires none)

    # ---------------------------------------------------------------- input
    def handle(self, msg, link: UdpLink, view: VehicleView) -> None:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint(msg, view)
        elif kind == "COMMAND_LONG":
            self._on_command(msg, link, view)
        elif kind == "SET_MODE":
            if msg.target_system == self.sysid:
                self._set_mode(msg.custom_mode, view)
        elif kind == "TIMESYNC" and msg.tc1 == 0:                 # PX4: tc1 = its own boot time (ns)
            link.send(link.mav.timesync_encode(self._boot_ns(view.t_s), msg.ts1))
        elif kind.startswith("PARAM_") and getattr(msg, "target_system", -1) in (self.sysid, 0):
            self._on_param(kind, msg, link)
        elif kind.startswith("MISSION_") and getattr(msg, "target_system", -1) in (self.sysid, 0):
            for reply in self.missions.handle(msg, link, view.t_s):
                link.send(reply)
        elif kind == "FILE_TRANSFER_PROTOCOL" and msg.target_system in (self.sysid, 0):
            link.send(_ftp_refusal(link, msg))

    # ---------------------------------------------------------------- parameters
    def _on_param(self, kind: str, msg, link: UdpLink) -> None:
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(self.params)):
                self._send_param(link, i)
        elif kind == "PARAM_REQUEST_READ":
            name = _param_name(msg.param_id)
            index = msg.param_index if msg.param_index >= 0 else (
                self.params.index(name) if name in BY_NAME else -1)
            if index < 0 or self.params.spec_at(index) is None:
                return self._param_refused(link, f"unknown param: {name or msg.param_index}")
            self._send_param(link, index)
        elif kind == "PARAM_SET":
            self._param_set(_param_name(msg.param_id), msg, link)

    def _param_set(self, name: str, msg, link: UdpLink) -> None:
        spec = BY_NAME.get(name)
        if spec is None:                              # PX4: logged, nothing answered
            return self._param_refused(link, f"unknown param: {name}")
        if msg.param_type != spec.kind:
            return self._param_refused(link, f"invalid param type: {name} type: {msg.param_type}")
        try:
            self.params.set(name, from_wire(spec.kind, msg.param_value))
        except ParamError as exc:
            self._param_refused(link, str(exc))
        self._send_param(link, self.params.index(name))     # the value now held, set or not

    def _send_param(self, link: UdpLink, index: int) -> None:
        spec = self.params.spec_at(index)
        link.send(link.mav.param_value_encode(spec.name.encode(), wire_value(spec, self.params[spec.name]),
                                              spec.kind, len(self.params), index))

    def _param_refused(self, link: UdpLink, text: str) -> None:
        self._reject("parameter request: " + text.split(":")[0])
        link.send(link.mav.statustext_encode(mav.MAV_SEVERITY_ERROR, text.encode()[:50]))

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1
        if self.rejected[reason] in (1, 10, 100, 1000):
            log.warning("vehicle %d rejected %s (%d so far)", self.sysid, reason, self.rejected[reason])

    def _on_setpoint(self, m, view: VehicleView) -> None:
        if m.target_system not in (self.sysid, 0):
            return self._reject("setpoint for another system")
        if m.coordinate_frame not in (px4.FRAME_LOCAL_NED, px4.FRAME_BODY_NED, px4.FRAME_BODY_FRD):
            return self._reject(f"setpoint in unsupported frame {m.coordinate_frame}")
        mask = m.type_mask
        use_pos, use_vel = not mask & px4.IGNORE_POS, not mask & px4.IGNORE_VEL
        use_yaw, use_rate = not mask & px4.IGNORE_YAW, not mask & px4.IGNORE_YAW_RATE
        values = [m.x, m.y, m.z, m.vx, m.vy, m.vz, m.yaw, m.yaw_rate]
        used = [use_pos] * 3 + [use_vel] * 3 + [use_yaw, use_rate]
        if any(u and not math.isfinite(v) for u, v in zip(used, values)):
            return self._reject("setpoint with NaN or infinity")
        pos = np.array([m.x, m.y, m.z]) if use_pos else None
        vel = np.array([m.vx, m.vy, m.vz]) if use_vel else None
        if pos is None and vel is None:
            return self._reject("setpoint with neither position nor velocity")
        if vel is not None and np.linalg.norm(vel) > self.cfg.speed_absurd_m_s:
            return self._reject("setpoint with an absurd velocity")
        if pos is not None and np.abs(pos).max() > self.cfg.position_absurd_m:
            return self._reject("setpoint with an absurd position")
        if use_rate and abs(m.yaw_rate) > 10.0:
            return self._reject("setpoint with an absurd yaw rate")
        if m.coordinate_frame != px4.FRAME_LOCAL_NED:
            c, s = math.cos(view.att[2]), math.sin(view.att[2])
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            vel = rot @ vel if vel is not None else None
            pos = view.pos + rot @ pos if pos is not None else None
        prev = self.setpoint
        if prev is None or view.t_s - prev.t_s > self.cfg.offboard_max_gap_s:
            self.stream_start_s = view.t_s
        self.setpoint = Setpoint(view.t_s, pos, vel, m.yaw if use_yaw else None,
                                 m.yaw_rate if use_rate else None)
        self.setpoints_received += 1

    def _on_command(self, m, link: UdpLink, view: VehicleView) -> None:
        if m.target_system not in (self.sysid, 0) or m.target_component not in (
                0, px4.COMPONENT_AUTOPILOT, px4.COMPONENT_CAMERA):
            return self._reject("command for another system or component")
        handler = {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            mav.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mav.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mav.MAV_CMD_NAV_LAND: self._cmd_land,
            mav.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_message_interval,
            mav.MAV_CMD_IMAGE_START_CAPTURE: self._cmd_capture,
            mav.MAV_CMD_IMAGE_STOP_CAPTURE: self._cmd_stop_capture,
            mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: self._cmd_gimbal,
        }.get(m.command)
        params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        result = mav.MAV_RESULT_UNSUPPORTED if handler is None else handler(params, link, view)
        link.send(link.mav.command_ack_encode(m.command, result, 0, 0, msg_src(m)[0], msg_src(m)[1]))
        for target, reply in self._pending:
            target.send(reply)
        self._pending.clear()

    def _cmd_arm(self, p, link, view) -> int:
        if p[0] == 1.0:
            if not self.armed and not view.on_ground:
                return mav.MAV_RESULT_DENIED
            if not self.armed and self._battery_level(view) >= BAT_CRITICAL:
                self._statustext("Arming denied: battery critical")
                return mav.MAV_RESULT_DENIED
            if not self.armed:
                self.armed, self.mode, self.hold_pos = True, px4.HOLD, view.pos.copy()
                self.home_pos, self.fence_breached = view.pos.copy(), False
                self.landed_since_s = view.t_s
            return mav.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if self.armed and not view.on_ground and _whole(p[1]) != 21196:
                return mav.MAV_RESULT_DENIED
            self.armed = False
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_DENIED

    def _cmd_set_mode(self, p, link, view) -> int:
        if not _whole(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav.MAV_RESULT_DENIED
        return self._set_mode(px4.custom_mode(_whole(p[1]), _whole(p[2])), view)

    def _set_mode(self, custom: int, view: VehicleView) -> int:
        if custom == px4.OFFBOARD:
            if self.battery_warning >= BAT_CRITICAL and self.params["COM_LOW_BAT_ACT"] in (BAT_LAND, BAT_RETURN):
                return mav.MAV_RESULT_DENIED              # the battery failsafe is flying it home or down
            sp = self.setpoint
            if (sp is None or view.t_s - sp.t_s > self.cfg.offboard_max_gap_s or self.stream_start_s is None
                    or view.t_s - self.stream_start_s < self.cfg.offboard_min_stream_s):
                self._statustext(f"Offboard rejected: setpoints must stream {self.cfg.offboard_min_stream_s:g} s "
                                 f"with no gap over {self.cfg.offboard_max_gap_s:g} s")
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
        elif custom == px4.TAKEOFF:
            return self._cmd_takeoff([math.nan] * 7, None, view)
        elif custom not in (px4.HOLD, px4.POSCTL, px4.LAND, px4.RTL):
            return mav.MAV_RESULT_UNSUPPORTED
        if custom in (px4.HOLD, px4.POSCTL, px4.RTL):
            self.hold_pos = self._stopping_point(view)
        if custom == px4.LAND:
            self.hold_pos = view.pos.copy()
        self.mode = custom
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_takeoff(self, p, link, view) -> int:
        if not self.armed:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        alt = p[6] - self.home_amsl_m if math.isfinite(p[6]) else self.params["MIS_TAKEOFF_ALT"]
        if not 0.5 <= alt <= 500.0:
            return mav.MAV_RESULT_DENIED
        self.hold_pos = np.array([view.pos[0], view.pos[1], self.home_pos[2] - alt])
        self.mode = px4.TAKEOFF
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_land(self, p, link, view) -> int:
        if not self.armed:
            return mav.MAV_RESULT_DENIED
        self.mode, self.hold_pos = px4.LAND, view.pos.copy()
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p, link, view) -> int:
        msg = self._message(_whole(p[0], invalid=-1), link, view)
        if msg is None:
            return mav.MAV_RESULT_DENIED
        self._pending.append((link, msg))
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_message_interval(self, p, link, view) -> int:
        msg_id, interval_us = _whole(p[0], invalid=-1), p[1]
        if self._message(msg_id, link, view) is None:
            return mav.MAV_RESULT_DENIED
        table = self._intervals[link.name]
        if interval_us == -1:
            table.pop(msg_id, None)
        elif interval_us == 0:
            table[msg_id] = DEFAULT_INTERVALS_S["offboard"].get(msg_id, 1.0)
        elif interval_us > 0:
            table[msg_id] = max(interval_us * 1e-6, 0.001)
        else:
            return mav.MAV_RESULT_DENIED
        self._next_due.pop((link.name, msg_id), None)
        self._soonest.pop(link.name, None)
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_gimbal(self, p, link, view) -> int:
        """Pitch (deg, negative down; NaN: unchanged) of the capture camera's gimbal."""
        if math.isnan(p[0]):
            return mav.MAV_RESULT_ACCEPTED
        if not -90.0 <= p[0] <= 30.0:
            return mav.MAV_RESULT_DENIED
        self.gimbal_pitch_deg = float(p[0])
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_capture(self, p, link, view) -> int:
        """One image numbered param4, now or at the instant of params 5 and 6 (whole
        seconds and milliseconds of ``time_boot_ms``; both 0 or NaN: now). An instant
        already past fires now; one of a sequence already waiting moves it."""
        sequence, at_s = _whole(p[3]), self._instant_s(p[4], p[5])
        if at_s is not None and (sequence, at_s) in self._fired:
            return mav.MAV_RESULT_ACCEPTED
        if at_s is not None and at_s > view.t_s + MAX_CAPTURE_AHEAD_S:
            return mav.MAV_RESULT_DENIED
        if at_s is not None and at_s > view.t_s + 1e-9:
            self._timed[sequence] = (at_s, link)
            return mav.MAV_RESULT_ACCEPTED
        self._pending.append((link, self._capture(sequence, link, view)))
        if at_s is not None:
            self._fired.append((sequence, at_s))
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_stop_capture(self, p, link, view) -> int:
        """Every timed capture not yet due is called off."""
        self._timed.clear()
        return mav.MAV_RESULT_ACCEPTED

    def _instant_s(self, whole_s: float, ms: float) -> float | None:
        if not (math.isfinite(whole_s) and math.isfinite(ms)) or (whole_s == 0 and ms == 0):
            return None
        return self.boot_s + whole_s + ms * 1e-3

    def _fire_timed(self, view: VehicleView) -> None:
        """The captures due; none once the setpoints have stopped: the agent that set
        them is gone (its timers with it, on a vehicle), and its team has dropped the capture."""
        if not self.streaming:
            self._statustext("Camera: timed capture called off, no commander")
            self._timed.clear()
            return
        for sequence, (at_s, link) in sorted(self._timed.items(), key=lambda item: item[1][0]):
            if view.t_s + 1e-9 >= at_s:
                del self._timed[sequence]
                link.send(self._capture(sequence, link, view))
                self._fired.append((sequence, at_s))

    def _capture(self, sequence: int, link: UdpLink, view: VehicleView):
        """The image taken: the world told, and CAMERA_IMAGE_CAPTURED for ``link``."""
        self.capture_index += 1
        self.on_capture(Capture(view.t_s, sequence, self.gimbal_pitch_deg))
        lat, lon, alt = self._geodetic(view.pos)
        yaw = view.att[2]
        q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        return link.mav.camera_image_captured_encode(
            self._boot_ms(view.t_s), self._unix_us(view.t_s), 1, lat, lon, alt,
            int((self.home_pos[2] - view.pos[2]) * 1000), q, self.capture_index, 1, b"")

    # ---------------------------------------------------------------- control
    @property
    def streaming(self) -> bool:
        """Setpoints arrived recently: lockstep waits for this vehicle."""
        return self.setpoint is not None and self._last_view_t - self.setpoint.t_s <= self.cfg.offboard_max_gap_s

    def control(self, view: VehicleView, dt: float) -> tuple[np.ndarray, float]:
        """The velocity (world, m/s) and yaw (rad) for the inner loops."""
        self._last_view_t = view.t_s
        cfg = self.cfg
        if self.yaw_sp is None:
            self.yaw_sp = float(view.att[2])
        if not self.armed:
            self.yaw_sp = float(view.att[2])
            return np.zeros(3), self.yaw_sp
        if self.mode == px4.OFFBOARD and (self.setpoint is None
                                          or view.t_s - self.setpoint.t_s > self.params["COM_OF_LOSS_T"]):
            self._offboard_lost(view)
        self._check_fence(view)
        self._check_battery(view)
        if self.mode == px4.OFFBOARD:
            return self._limited(*self._offboard(view, dt))
        if self.hold_pos is None:
            self.hold_pos = view.pos.copy()
        vel = cfg.hold_gain_1_s * (self.hold_pos - view.pos)
        p = self.params
        if self.mode == px4.TAKEOFF:
            vel[2] = np.clip(vel[2], -p["MPC_TKO_SPEED"], p["MPC_TKO_SPEED"])
            if abs(view.pos[2] - self.hold_pos[2]) < 0.3:
                self.mode = px4.HOLD
        elif self.mode == px4.RTL:
            vel = self._return(view)
        if self.mode == px4.LAND:
            vel[2] = px4.land_descent_m_s(self.home_pos[2] - view.pos[2], p["MPC_Z_V_AUTO_DN"], p["MPC_LAND_SPEED"],
                                          p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"])
            if view.on_ground:
                self.landed_since_s = self.landed_since_s or view.t_s
                if 0 <= p["COM_DISARM_LAND"] < view.t_s - self.landed_since_s:
                    self.armed, self.mode = False, px4.HOLD
                    self._statustext("Landing detected, disarmed")
            else:
                self.landed_since_s = None
        if not view.on_ground:
            self.landed_since_s = None
        return self._limited(vel, self.yaw_sp)

    def _limited(self, vel: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        """The commanded velocity within MPC_XY_VEL_MAX and the vertical limits."""
        p = self.params
        xy = math.hypot(vel[0], vel[1])
        if xy > p["MPC_XY_VEL_MAX"]:
            vel = vel.copy()
            vel[:2] *= p["MPC_XY_VEL_MAX"] / xy
        vel[2] = min(max(vel[2], -p["MPC_Z_VEL_MAX_UP"]), p["MPC_Z_VEL_MAX_DN"])
        return vel, yaw

    def _offboard_lost(self, view: VehicleView) -> None:
        action = int(self.params["COM_OBL_RC_ACT"])
        name = {OBL_RETURN: "Return", OBL_LAND: "Land"}.get(action, "Hold")
        log.warning("vehicle %d: offboard setpoints lost, failsafe to %s", self.sysid, name)
        self._statustext(f"Failsafe: offboard signal lost, {name.lower()}")
        self._failsafe({OBL_RETURN: px4.RTL, OBL_LAND: px4.LAND}.get(action, px4.HOLD), view)

    def _failsafe(self, mode: int, view: VehicleView) -> None:
        self.mode = mode
        self.hold_pos = self._stopping_point(view) if mode in (px4.HOLD, px4.RTL) else view.pos.copy()

    def _check_fence(self, view: VehicleView) -> None:
        """PX4's geofence: beyond GF_MAX_HOR_DIST from home or GF_MAX_VER_DIST above it,
        GF_ACTION once per breach (again only after coming back inside)."""
        p = self.params
        if view.on_ground:
            return
        rel = view.pos - self.home_pos
        out = (0 < p["GF_MAX_HOR_DIST"] < math.hypot(rel[0], rel[1])) or (0 < p["GF_MAX_VER_DIST"] < -rel[2])
        if out and not self.fence_breached:
            action = int(p["GF_ACTION"])
            if action != GF_NONE:
                self._statustext("Geofence violated" + {GF_WARNING: "", GF_HOLD: ": holding",
                                                        GF_RETURN: ": returning", GF_LAND: ": landing"}[action])
                log.warning("vehicle %d: geofence breached (action %d)", self.sysid, action)
            if action in (GF_HOLD, GF_RETURN, GF_LAND):
                self._failsafe({GF_HOLD: px4.HOLD, GF_RETURN: px4.RTL, GF_LAND: px4.LAND}[action], view)
        self.fence_breached = out

    def _battery_level(self, view: VehicleView) -> int:
        p, charge = self.params, view.battery_charge
        return (BAT_EMERGENCY if charge < p["BAT_EMERGEN_THR"] else BAT_CRITICAL if charge < p["BAT_CRIT_THR"]
                else BAT_LOW if charge < p["BAT_LOW_THR"] else BAT_OK)

    def _check_battery(self, view: VehicleView) -> None:
        """PX4's battery failsafe: a warning when low; at critical COM_LOW_BAT_ACT (return
        or land), at emergency land; each once, as the level is reached."""
        level = self._battery_level(view)
        if level <= self.battery_warning:
            self.battery_warning = level if view.on_ground else self.battery_warning
            return
        self.battery_warning = level
        action = int(self.params["COM_LOW_BAT_ACT"])
        text = {BAT_LOW: "Low battery level! Return advised", BAT_CRITICAL: "Critical battery level!",
                BAT_EMERGENCY: "Emergency battery level! Landing"}[level]
        log.warning("vehicle %d: %s (%.0f %%)", self.sysid, text, 100 * view.battery_charge)
        self._statustext(text)
        if view.on_ground or level == BAT_LOW or action not in (BAT_LAND, BAT_RETURN):
            return
        if level == BAT_CRITICAL and action == BAT_RETURN and self.mode not in (px4.RTL, px4.LAND):
            self._failsafe(px4.RTL, view)
        elif (level == BAT_EMERGENCY or action == BAT_LAND) and self.mode != px4.LAND:
            self._failsafe(px4.LAND, view)

    def _return(self, view: VehicleView) -> np.ndarray:
        """RTL: climb to RTL_RETURN_ALT above home (or stay higher), fly over home at
        MPC_XY_CRUISE, then land."""
        p, home = self.params, self.home_pos
        safe_down = min(self.hold_pos[2], home[2] - p["RTL_RETURN_ALT"])
        vel = np.zeros(3)
        vel[2] = self.cfg.hold_gain_1_s * (safe_down - view.pos[2])
        if view.pos[2] > safe_down + 1.0:
            return vel                                       # climb first
        to_home = home[:2] - view.pos[:2]
        dist = float(np.linalg.norm(to_home))
        if dist < self.cfg.home_reached_m and np.linalg.norm(view.vel[:2]) < 0.5:
            self.mode, self.hold_pos = px4.LAND, np.array([home[0], home[1], view.pos[2]])
            return vel
        vel[:2] = to_home / max(dist, 1e-9) * min(p["MPC_XY_CRUISE"], self.cfg.hold_gain_1_s * dist)
        return vel

    def _stopping_point(self, view: VehicleView) -> np.ndarray:
        """Where the vehicle comes to rest braking at 1.5 m/s^2: Hold brakes, then holds."""
        stop = view.pos.copy()
        stop[:2] += view.vel[:2] * np.linalg.norm(view.vel[:2]) / (2 * 1.5)
        return stop

    def _offboard(self, view: VehicleView, dt: float) -> tuple[np.ndarray, float]:
        sp = self.setpoint
        vel = np.zeros(3)
        if sp.velocity is not None:
            vel += sp.velocity
        if sp.position is not None:
            vel += self.cfg.hold_gain_1_s * (sp.position - view.pos)
        step = math.radians(self.params["MPC_YAWRAUTO_MAX"]) * dt
        if sp.yaw is not None:
            err = (sp.yaw - self.yaw_sp + math.pi) % (2 * math.pi) - math.pi
            self.yaw_sp += float(np.clip(err, -step, step))
        elif sp.yaw_rate is not None:
            self.yaw_sp += float(np.clip(sp.yaw_rate * dt, -step, step))
        self.yaw_sp = (self.yaw_sp + math.pi) % (2 * math.pi) - math.pi
        return vel, self.yaw_sp

    # ---------------------------------------------------------------- output
    def telemetry(self, view: VehicleView) -> None:
        """Fire the timed captures that are due, then send every message due on every link."""
        if self._timed:
            self._fire_timed(view)
        if self.missions.uploads:
            for link, msg in self.missions.retries({link.name: link for link in self.links}, view.t_s):
                link.send(msg)
        for link in self.links:
            if view.t_s + 1e-9 < self._soonest.get(link.name, -math.inf):
                continue
            soonest = math.inf
            for msg_id, interval in self._intervals[link.name].items():
                key = (link.name, msg_id)
                phase = self.stream_phase_s
                due = self._next_due.get(key, math.ceil((view.t_s - phase) / interval - 1e-9) * interval + phase)
                if view.t_s + 1e-9 >= due:
                    msg = self._message(msg_id, link, view)
                    if msg is not None:
                        link.send(msg)
                    due = self._next_due[key] = due + interval if view.t_s - due < interval else view.t_s + interval
                soonest = min(soonest, due)
            self._soonest[link.name] = soonest

    def set_stream_phase(self, phase_s: float) -> None:
        """Stream at the world clock's multiples of each interval plus ``phase_s``."""
        self.stream_phase_s = phase_s
        self._next_due.clear()
        self._soonest.clear()

    def _statustext(self, text: str) -> None:
        for link in self.links:
            link.send(link.mav.statustext_encode(mav.MAV_SEVERITY_WARNING, text.encode()[:50]))

    def _geodetic(self, pos: np.ndarray) -> tuple[int, int, int]:
        """A local position as MAVLink's (lat 1e-7 deg, lon 1e-7 deg, alt mm AMSL)."""
        lat, lon, alt = to_geodetic(self.origin, *pos)
        return int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), int(round(float(alt) * 1000))

    @property
    def home_amsl_m(self) -> float:
        return self.origin.alt_amsl_m - float(self.home_pos[2])

    def _boot_ms(self, t_s: float) -> int:
        return int(round((t_s - self.boot_s) * 1000))

    def _boot_ns(self, t_s: float) -> int:
        return int(round((t_s - self.boot_s) * 1e9))

    @staticmethod
    def _unix_us(t_s: float) -> int:
        return int(round((px4.COMMON_EPOCH_UNIX_S + t_s) * 1e6))

    @property
    def base_mode(self) -> int:
        return mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def _battery_status(self, m, v: VehicleView):
        f = _battery_status_fields(v)
        left_s = max(int(v.battery_left_s), 1) if v.battery_left_s > 0 else 0      # 0: unknown
        return m.battery_status_encode(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767,
                                       f["voltages"], f["current_battery"], f["current_consumed"], -1,
                                       f["battery_remaining"], left_s, CHARGE_STATE[self.battery_warning])

    def landed_state(self, view: VehicleView) -> int:
        if view.on_ground and not (self.armed and self.mode == px4.TAKEOFF):
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.mode == px4.TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        if self.mode == px4.LAND:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    def _message(self, msg_id: int, link: UdpLink, v: VehicleView):
        m, t_ms = link.mav, self._boot_ms(v.t_s)
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            return m.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, self.base_mode, self.mode,
                                      mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY, 3)
        if msg_id == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return m.local_position_ned_encode(t_ms, *v.pos, *v.vel)
        if msg_id == mav.MAVLINK_MSG_ID_ATTITUDE:
            return m.attitude_encode(t_ms, *v.att, *v.rates)
        if msg_id == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = self._geodetic(v.pos)
            hdg = int(math.degrees(v.att[2]) % 360 * 100)
            return m.global_position_int_encode(t_ms, lat, lon, alt, int(round((self.home_pos[2] - v.pos[2]) * 1000)),
                                                *(int(x * 100) for x in v.vel), hdg)
        if msg_id == mav.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = self._geodetic(v.pos)
            speed = int(math.hypot(v.vel[0], v.vel[1]) * 100)
            cog = int(math.degrees(math.atan2(v.vel[1], v.vel[0])) % 360 * 100)
            c, mm = self.cfg, lambda metres: int(round(metres * 1000))
            return m.gps_raw_int_encode(self._unix_us(v.t_s), c.gnss_fix_type, lat, lon, alt, 80, 120, speed, cog, 12,
                                        h_acc=mm(c.gnss_h_acc_m), v_acc=mm(c.gnss_v_acc_m))
        if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            fence = GEOFENCE if self.params["GF_MAX_HOR_DIST"] > 0 or self.params["GF_MAX_VER_DIST"] > 0 else 0
            healthy = SENSORS | (0 if self.fence_breached else GEOFENCE) | (
                BATTERY if self.battery_warning < BAT_CRITICAL else 0)
            return m.sys_status_encode(SENSORS | GEOFENCE | BATTERY, SENSORS | fence | BATTERY, healthy, 200,
                                       int(v.battery_v * 1000), int(v.battery_a * 100),
                                       int(round(100 * v.battery_charge)), 0, 0, 0, 0, 0, 0)
        if msg_id == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            return self._battery_status(m, v)
        if msg_id == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return m.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state(v))
        if msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:
            return m.home_position_encode(*self._geodetic(self.home_pos), *map(float, self.home_pos), [1, 0, 0, 0],
                                          0, 0, 0, self._unix_us(v.t_s))
        if msg_id == mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            return m.gps_global_origin_encode(*self._geodetic(np.zeros(3)), self._unix_us(v.t_s))
        if msg_id == mav.MAVLINK_MSG_ID_SYSTEM_TIME:
            return m.system_time_encode(self._unix_us(v.t_s), t_ms)
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
            return m.autopilot_version_encode(caps, (1 << 24) | (15 << 16), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                              0, 0, 1000 + self.sysid)
        return None


def _battery_status_fields(v: VehicleView, cells: int = 4) -> dict:
    """BATTERY_STATUS as PX4 fills it: cell voltages (mV, unknown slots UINT16_MAX),
    current (cA), consumed (mAh), remaining (%)."""
    cell_mv = int(v.battery_v * 1000 / cells)
    return {"voltages": [cell_mv] * cells + [65535] * (10 - cells), "current_battery": int(v.battery_a * 100),
            "current_consumed": int(v.battery_used_mah), "battery_remaining": int(round(100 * v.battery_charge))}


def _whole(param: float, invalid: int = 0) -> int:
    """A COMMAND_LONG parameter that stands for an integer; ``invalid`` if it is not a
    finite number within int32."""
    return int(param) if math.isfinite(param) and abs(param) < 2**31 else invalid


def _ftp_refusal(link: UdpLink, msg):
    """MAVLink FTP's NAK, FileNotFound: a client that tries FTP first (MAVProxy's parameter
    download) goes on to the parameter protocol at once instead of waiting for a timeout."""
    req = bytes(msg.payload)
    seq = int.from_bytes(req[0:2], "little")
    reply = bytearray(251)
    reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    reply[2], reply[3], reply[4], reply[5] = req[2], FTP_NAK, 1, req[3]
    reply[12] = FTP_ERR_FILE_NOT_FOUND
    return link.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply))


def _param_name(raw) -> str:
    """PARAM_*'s param_id: up to 16 characters, NUL-padded (bytes or str, as pymavlink gives it)."""
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\x00", 1)[0]


def msg_src(m) -> tuple[int, int]:
    return m.get_srcSystem(), m.get_srcComponent()
