"""Relative localization in the follower's agent: the fixes its vision makes
(:mod:`vision`) are filtered (:mod:`relative_fusion`), and its position for the
controller is the leader's estimate plus the filtered relative position, so that the
formation is as precise as the relative geometry whatever the two GNSS biases are.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from protocol.messages import LOCALIZATION, PredictedTrajectory, RelativeFixReport, UavState, UwbRange
from protocol.run_log import RunFiles

from .relative_fusion import FusionSettings, RelativeFilter, horizontal_fix
from .trajectory import BRAKE_ACCEL_M_S2, OFFBOARD_LOSS_S, coast_and_brake, prediction_at

LEADER_STATE_MAX_AGE_S = 0.5
REPORT_GAP_S = 0.5           # the leader's velocity reports further apart say nothing of its motion between them
# state: index in messages.LOCALIZATION; uwb_range_m: the mean UWB range to the leader over UWB_WINDOW_S
FUSED_COLUMNS = ["t_s", "rel_north_m", "rel_east_m", "state", "rel_down_m", "uwb_range_m"]
UWB_WINDOW_S = 2.0
# age_s: how old the fix was when the filter took it (its latency over the link and the vision)
RELLOC_COLUMNS = ["t_s", "rel_north_m", "rel_east_m", "rel_down_m", "matches", "inliers", "valid", "age_s"]


@dataclass(frozen=True)
class SilentLeader:
    """How a leader that is not heard moves, by the team's rule for a silent mate
    (uav_agent.executor: each side stops alike, and a vehicle whose agent is gone does
    so too): on its prediction until it finds the follower silent, ``silent_s`` after
    its last message, then on at its last velocity until ``coast_s`` after that message
    and braking at ``brake_accel_m_s2``. The relative estimate is carried on that model
    through a link cut, however long, instead of falling back on the two GNSS biases
    (their difference would move the holding team by a metre or more), its uncertainty
    growing by ``sigma_m_s`` as a random walk: a leader holding on its own GNSS drifts
    with its bias (about 1 m over 2 min: 0.13 m per square-root second)."""
    silent_s: float = 1.0
    coast_s: float = OFFBOARD_LOSS_S
    brake_accel_m_s2: float = BRAKE_ACCEL_M_S2
    sigma_m_s: float = 0.13


class FollowerLocalizer:
    """Follower side: the vision's fixes, filtered into its position."""

    def __init__(self, bus, keys, uav_id: int, leader_id: int, files: RunFiles = RunFiles(None),
                 fusion: FusionSettings = FusionSettings(), silent: SilentLeader = SilentLeader()) -> None:
        self.uav_id, self.leader_id = uav_id, leader_id
        self.silent = silent
        self._silent_until_s = -math.inf             # the last step the leader was silent on
        self._modelled: tuple[float, tuple[np.ndarray, np.ndarray]] | None = None   # its modelled kinematics then
        self.ranges: deque[UwbRange] = deque(maxlen=30)
        self.leader_state: UavState | None = None
        self.leader_prediction: PredictedTrajectory | None = None
        self.fixes: deque[RelativeFixReport] = deque(maxlen=100)
        self.fusion, self.filter = fusion, RelativeFilter(fusion)
        self.down_m: float | None = None              # measured height difference, follower - leader (median)
        self.height_bias_m: float | None = None       # the estimates' height difference less the measured one
        self._measured_downs: deque[float] = deque(maxlen=fusion.height_window)
        self._bias_samples: deque[float] = deque(maxlen=fusion.height_window)
        self._estimated_down: deque[tuple[float, float]] = deque(maxlen=200)   # (t, follower - leader by estimates)
        self._step_lead: tuple[float, tuple[np.ndarray, np.ndarray] | None] = (-1.0, None)
        self._reports: deque[tuple[float, np.ndarray]] = deque(maxlen=200)   # the leader's velocities, as they came
        self._last_report: tuple[float, np.ndarray] | None = None
        self._used: deque[tuple[float, float, np.ndarray]] = deque(maxlen=400)   # (mid-time, dt, leader velocity)
        self._lock = threading.Lock()
        self._fix_rows: list[tuple] = []              # relloc.csv rows of this step's fixes, written after it
        self._fixes_log = files.log("relloc", RELLOC_COLUMNS, 1)
        self._fused_log = files.log("localization", FUSED_COLUMNS)
        bus.subscribe(keys.relative_fix(uav_id), RelativeFixReport, self._on_fix, inline=True)
        bus.subscribe(keys.uwb(uav_id), UwbRange, self.ranges.append, inline=True)

    def _on_fix(self, fix: RelativeFixReport) -> None:
        if fix.uav_id == self.uav_id and fix.leader_id == self.leader_id:
            with self._lock:
                self.fixes.append(fix)

    def note_leader_state(self, s: UavState) -> None:
        self.leader_state = s
        with self._lock:
            self._reports.append((s.t_s, np.array([s.vn_m_s, s.ve_m_s])))

    def note_own_height(self, t_s: float, down_m: float) -> None:
        """This step's altitude estimate, against the leader's at the same time: what each
        fix's measured height difference is compared with."""
        s = self.leader_state
        if s is not None and abs(t_s - s.t_s) <= LEADER_STATE_MAX_AGE_S:
            self._estimated_down.append((t_s, down_m - (s.down_m + s.vd_m_s * (t_s - s.t_s))))

    def _estimated_down_at(self, t_s: float) -> float | None:
        """The estimates' height difference at t_s, interpolated (held beyond the
        record, None more than 0.1 s outside it)."""
        h = self._estimated_down
        if not h or not h[0][0] - 0.1 <= t_s <= h[-1][0] + 0.1:
            return None
        later = None
        for t, d in reversed(h):                       # t_s is this step's or a recent fix's
            if t <= t_s:
                if later is None or later[0] <= t:
                    return d
                return d + (later[1] - d) * (t_s - t) / (later[0] - t)
            later = (t, d)
        return h[0][1]

    def _fold_height(self, t_fix: float, measured_down_m: float) -> float | None:
        """The height difference to take a fix with, or None if the fix's own is not
        plausible: farther than the gate from the altitude estimates' difference at the
        fix's time (a fix both estimates contradict is wrong, whatever its checks said).
        A plausible one enters the medians of the measured difference and of the
        estimates' bias against it (a bias drifts slowly; the UAVs' climbs do not enter
        it); see :meth:`height_difference_at`."""
        estimated = self._estimated_down_at(t_fix)
        if estimated is not None and abs(estimated - measured_down_m) > self.fusion.height_gate_m:
            return None
        self._measured_downs.append(measured_down_m)
        self.down_m = float(np.median(self._measured_downs))
        if estimated is None:                         # no estimates then: the fixes' median
            return self.down_m
        self._bias_samples.append(estimated - measured_down_m)
        self.height_bias_m = float(np.median(self._bias_samples))
        return estimated - self.height_bias_m

    def height_difference_at(self, t_s: float) -> float | None:
        """Follower minus leader, down: the estimates' difference at t_s less its bias,
        which follows the UAVs' climbs at once whatever the fixes' rate; the fixes'
        median until the bias is known."""
        estimated = self._estimated_down_at(t_s)
        if estimated is None or self.height_bias_m is None:
            return self.down_m
        return estimated - self.height_bias_m

    def note_leader_prediction(self, p: PredictedTrajectory) -> None:
        self.leader_prediction = p

    def update(self, t_s: float, own_velocity_ne: np.ndarray) -> str:
        """Move the relative filter to t_s; the localization state. The fixes that came
        in are folded in by ``fold_fixes``, after the step's setpoint. The leader's
        kinematics at t_s are kept for the step's ``position`` and ``record_fused`` (one
        lookup, one consistent value)."""
        lead, silent = self.leader_at(t_s), self._leader_silent(t_s)
        self._step_lead = (t_s, lead)
        self._rebase_on_return(t_s, lead, silent)
        if lead is not None:
            sigma = self.silent.sigma_m_s if silent else 0.0
            moved = self.filter.propagate(t_s, np.asarray(own_velocity_ne) - lead[1], sigma)
            if moved > 0:
                self._used.append((t_s - moved / 2, moved, lead[1]))
        self._correct_leader_motion()
        if lead is None:
            return "gnss"
        if silent and self.filter.r is not None:
            return "relative_degraded"               # the team holds: a switch to GNSS would move it by the biases
        return self.filter.state(t_s, self._silent_until_s)

    def _rebase_on_return(self, t_s: float, lead, silent: bool) -> None:
        """Through a silence the follower's position (the modelled leader plus r) is dead
        reckoned in the leader's frame; the leader heard again says where it really went
        (a vehicle whose agent died flies on to its last setpoint, not its last velocity).
        r takes the difference, so that the follower's position goes on without a jump and
        r is the leader's real relative position: the holding team does not move by the
        model's error (1.5 m, for a leader killed while accelerating)."""
        if silent and lead is not None:
            self._modelled, self._silent_until_s = (t_s, lead), t_s
        elif self._modelled is not None and lead is not None:
            t_m, (pos_m, vel_m) = self._modelled
            self.filter.shift(pos_m + vel_m * (t_s - t_m) - lead[0])
            self._modelled = None

    def _correct_leader_motion(self) -> None:
        """The filter moved with the leader's velocity as predicted then; its reported
        velocities come later over the link. Each interval they span is moved again by
        the difference (exact for the additive model), so a stale prediction does not
        stay in the relative position."""
        with self._lock:
            reports, self._reports = self._reports, deque(maxlen=200)
        correction = np.zeros(2)
        for t1, v1 in sorted(reports, key=lambda r: r[0]):
            last = self._last_report
            if last is not None and t1 <= last[0]:
                continue
            while self._used and self._used[0][0] <= t1:
                t_mid, dt, v_used = self._used.popleft()
                if last is not None and t_mid > last[0] and t1 - last[0] <= REPORT_GAP_S:
                    v_reported = last[1] + (v1 - last[1]) * (t_mid - last[0]) / (t1 - last[0])
                    correction += (v_used - v_reported) * dt
            self._last_report = (t1, v1)
        if correction.any():
            self.filter.shift(correction)

    def fold_fixes(self) -> None:
        """Fold the fixes that came in into the filter (each at its own time: a fix
        folded a step later gives the same estimate from then on)."""
        with self._lock:
            fixes, self.fixes = list(self.fixes), deque()
        now_s = self._step_lead[0]
        for fix in fixes:
            rel = np.array([fix.rel_north_m, fix.rel_east_m, fix.rel_down_m])
            down = self._fold_height(fix.t_s, fix.rel_down_m) if fix.valid else None
            used = down is not None and self.filter.fix(fix.t_s, horizontal_fix(rel, down))
            if self._fixes_log:
                self._fix_rows.append((f"{fix.t_s:.3f}", *map(float, rel), fix.matches, fix.inliers, int(used),
                                       f"{now_s - fix.t_s:.3f}"))

    def leader_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The leader's estimated position and velocity at t_s: from its prediction
        (it knows its own accelerations), else extrapolated from its latest state; on
        the model of a silent leader once it has not been heard for ``silent_s``."""
        s = self.leader_state
        if s is not None and self._leader_silent(t_s):
            noticed = s.t_s + self.silent.silent_s
            base = self._heard_leader_at(noticed, math.inf)
            vel = np.array([s.vn_m_s, s.ve_m_s])
            moved, now_vel = coast_and_brake(vel, self.silent.coast_s, self.silent.brake_accel_m_s2,
                                             np.array([t_s - s.t_s, self.silent.silent_s]))
            return base[0] + moved[0] - moved[1], now_vel[0]
        return self._heard_leader_at(t_s, self.silent.silent_s)

    def _leader_silent(self, t_s: float) -> bool:
        s = self.leader_state
        return s is not None and t_s - s.t_s > self.silent.silent_s

    def _heard_leader_at(self, t_s: float, max_age_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        p = self.leader_prediction
        if p is not None:
            found = prediction_at(p.t0_s, p.dt_s, p.states, t_s)
            if found is not None:
                return found
        s = self.leader_state
        if s is None or abs(t_s - s.t_s) > max_age_s:
            return None
        dt = t_s - s.t_s
        return np.array([s.north_m + s.vn_m_s * dt, s.east_m + s.ve_m_s * dt]), np.array([s.vn_m_s, s.ve_m_s])

    def position(self, t_s: float) -> np.ndarray | None:
        """The follower's position in the leader's frame of reference: the leader's
        estimate plus the filtered relative position (None if either is missing)."""
        lead = self._lead_of_step(t_s)
        return None if lead is None or self.filter.r is None else lead[0] + self.filter.r

    def record_fused(self, t_s: float, own_ne: np.ndarray, source: str) -> None:
        """The relative position the controller flies on (own estimate minus the
        leader's, both at t_s), and the fixes this step folded in: the logs, written
        after the step's setpoint."""
        self._write_fix_rows()
        lead = self._lead_of_step(t_s)
        if self._fused_log is None or lead is None:
            return
        rel = own_ne - lead[0]
        down = self.height_difference_at(t_s)
        down = math.nan if down is None else float(down)
        pair = {self.uav_id, self.leader_id}
        recent = [r.range_m for r in list(self.ranges) if {r.uav_a, r.uav_b} == pair and 0 <= t_s - r.t_s <= UWB_WINDOW_S]
        uwb = sum(recent) / len(recent) if recent else math.nan
        self._fused_log.row(f"{t_s:.3f}", float(rel[0]), float(rel[1]), LOCALIZATION.index(source), down, uwb)

    def _lead_of_step(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        cached_t, lead = self._step_lead
        return lead if cached_t == t_s else self.leader_at(t_s)

    def _write_fix_rows(self) -> None:
        rows, self._fix_rows = self._fix_rows, []
        for row in rows:
            self._fixes_log.row(*row)

    def close(self) -> None:
        self._write_fix_rows()
        for log_file in (self._fixes_log, self._fused_log):
            if log_file:
                log_file.close()

