"""One control step, free of the bus and of MAVLink: the estimate from the telemetry
and the position measurement, the executor's decision, the MPC's velocity and the
setpoint (horizontal velocity from the MPC, vertical from the altitude hold, the
heading rate-limited)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from protocol.config import ControlSettings
from protocol.messages import CaptureOrder, Localization, PredictedTrajectory, UavState
from protocol.model import UavModel

from .autopilot_client import Telemetry
from .estimator import HorizontalKalman, VerticalFilter
from .executor import ALTITUDE_GAIN_1_S, CLIMB_MAX_M_S, SINK_MAX_M_S, Decision, MissionExecutor, Observation
from .formation_mpc import FormationMpc, MpcSettings
from .position_source import Measurement
from .step_timing import StepTimes


@dataclass(frozen=True)
class VehicleFlags:
    armed: bool
    offboard: bool
    in_air: bool
    above_home_m: float = 0.0
    home_ne: np.ndarray | None = None
    battery_low: bool = False            # the autopilot's battery warning
    battery_failsafe: bool = False       # critical: the autopilot's own failsafe flies it home or down
    battery_left_s: float = -1.0         # flight time left at the present power (-1: unknown)
    battery_pct: float = -1.0            # the pack's charge (-1: unknown)


@dataclass(frozen=True)
class PeerInputs:
    """What the agent knows of its team mates and the other teams at this step."""
    alive: bool = True                                   # every team mate
    prediction: PredictedTrajectory | None = None        # a follower's leader's
    states: dict[int, UavState] = field(default_factory=dict)   # team mates' by UAV id
    capture_order: CaptureOrder | None = None
    commands: tuple[str, ...] = field(default_factory=tuple)
    others: tuple[UavState, ...] = ()                    # other teams' UAVs
    height_bias_m: float | None = None                   # a follower's altitude estimate's bias (relloc)


@dataclass(frozen=True)
class Setpoint:
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_rad: float


@dataclass(frozen=True)
class StepResult:
    state: np.ndarray                       # the estimate: p, v, a north; p, v, a east
    decision: Decision | None = None        # None: no mission
    setpoint: Setpoint | None = None
    predicted: np.ndarray | None = None     # (h, 6) north, east, vn, ve, an, ae (the MPC's prediction)


def _leader_state(peer: PeerInputs, executor: MissionExecutor) -> UavState | None:
    return peer.states.get(executor.team.uavs[0]) if executor.index else None


POSITION_JUMP_M = 3.0          # a measured position this far from the estimate restarts it


class ControlStep:
    def __init__(self, model: UavModel, control: ControlSettings) -> None:
        self.control = control
        self.mpc = FormationMpc(model, MpcSettings.of(control))
        self.kf = HorizontalKalman(model, control.period_s)
        self.vertical = VerticalFilter()
        self.u_prev = np.zeros(2)
        self.yaw_cmd: float | None = None
        self.solve_times = StepTimes()
        self._on_relative = False

    def restart_estimate(self) -> None:
        """The frame moved (the mission's origin came with a plan): start the filters anew."""
        self.kf.forget()
        self.vertical = VerticalFilter()

    def estimate(self, tel: Telemetry, meas: Measurement) -> np.ndarray:
        """The state from the step's measurement. A measurement from another source than
        the last (GNSS, or the leader's estimate plus the relative position: their
        difference is the GNSS bias, not motion), or this far from the estimate (a
        restarted relative filter), starts the filter again from it rather than crawl
        there, as an autopilot's estimator resets its position when its aiding changes."""
        x = self.kf.x
        on_relative = meas.localization != Localization.GNSS
        if on_relative != self._on_relative or (
                x is not None and float(np.hypot(*(np.asarray(meas.position_ne_m) - x[[0, 3]]))) > POSITION_JUMP_M):
            self.kf.forget()
        self._on_relative = on_relative
        return self.kf.update(meas.position_ne_m, np.array([tel.vn_m_s, tel.ve_m_s]), tel.t_s, self.u_prev,
                              meas.noise_m)

    def step(self, tel: Telemetry, meas: Measurement, yaw_rad: float, vehicle: VehicleFlags, peer: PeerInputs,
             executor: MissionExecutor | None) -> StepResult:
        x = self.estimate(tel, meas)
        if executor is None:
            return StepResult(x)
        down = self.vertical.update(tel.down_m, tel.vd_m_s, tel.t_s, executor.phase.holds_still)
        ob = Observation(tel.t_s, x, down, yaw_rad, vehicle.armed, vehicle.offboard, vehicle.in_air,
                         peer_alive=peer.alive, vd_m_s=self.vertical.vd_m_s, leader_prediction=peer.prediction,
                         leader_state=_leader_state(peer, executor), follower_states=peer.states,
                         others=peer.others, capture_order=peer.capture_order,
                         commands=list(peer.commands), above_home_m=vehicle.above_home_m,
                         home_ne=vehicle.home_ne, battery_low=vehicle.battery_low,
                         battery_failsafe=vehicle.battery_failsafe, battery_left_s=vehicle.battery_left_s,
                         battery_pct=vehicle.battery_pct,
                         height_bias_m=peer.height_bias_m,
                         capture_ready=meas.capture_ready)
        d = executor.decide(ob)
        u, predicted = self._solve(x, d)
        vd = 0.0
        if d.ref_pos is not None:
            target = d.down_m if d.down_m is not None else down
            vd = float(np.clip(ALTITUDE_GAIN_1_S * (target - down), -CLIMB_MAX_M_S, SINK_MAX_M_S))
        self.u_prev = u
        return StepResult(x, d, Setpoint(float(u[0]), float(u[1]), vd, self._yaw_setpoint(d.yaw_rad, yaw_rad)),
                          predicted)

    def _solve(self, x: np.ndarray, d: Decision) -> tuple[np.ndarray, np.ndarray | None]:
        if d.ref_pos is None:
            return np.zeros(2), None
        res = self.mpc.solve(x, d.ref_pos, d.ref_vel)
        self.solve_times.add(res.solve_time_s)
        return res.input_m_s, res.states[:, [0, 3, 1, 4, 2, 5]]

    def _yaw_setpoint(self, target: float, current: float) -> float:
        if self.yaw_cmd is None:
            self.yaw_cmd = current
        step = math.radians(self.control.yaw_rate_max_deg_s) * self.control.period_s
        err = (target - self.yaw_cmd + math.pi) % (2 * math.pi) - math.pi
        self.yaw_cmd = (self.yaw_cmd + float(np.clip(err, -step, step)) + math.pi) % (2 * math.pi) - math.pi
        return self.yaw_cmd
