"""Relative localization inside the agents: the leader publishes the features of its
downward frames; the follower pairs them with its own frame of the same time and
the UWB range, computes fixes on its own thread and filters them
(:mod:`relative_fusion`); its position for the controller is then the leader's
estimate plus the filtered relative position, so that the formation is as precise
as the relative geometry whatever the two GNSS biases are.
"""
from __future__ import annotations

import logging
import math
import os
import threading
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from protocol.downward_camera import DownwardCamera
from protocol.messages import LOCALIZATION, DownwardFrame, FeatureSet, PredictedTrajectory, UavState, UwbRange
from protocol.run_log import CsvLog

from .relative_fusion import FusionSettings, RelativeFilter, horizontal_fix
from .relative_pose import Features, RelativeFix, extract, match, relative_position
from .trajectory import prediction_at

log = logging.getLogger(__name__)
PAIR_TOLERANCE_S = 0.03        # frames farther apart in time are not paired
RANGE_TOLERANCE_S = 0.12
LEADER_STATE_MAX_AGE_S = 0.5
# state: index in messages.LOCALIZATION; uwb_range_m: the mean UWB range to the leader over UWB_WINDOW_S
FUSED_COLUMNS = ["t_s", "rel_north_m", "rel_east_m", "state", "rel_down_m", "uwb_range_m"]
UWB_WINDOW_S = 2.0
RELLOC_COLUMNS = ["t_s", "rel_north_m", "rel_east_m", "rel_down_m", "matches", "inliers", "valid"]


VISION_NICE = 10               # the vision threads' niceness: the control loop goes first on a busy core


def background_priority() -> None:
    """This thread below the process's others for the kernel's scheduler (Linux keeps a
    niceness per thread), and OpenCV without a thread pool of its own: images wait,
    control does not. OpenCV's calls release the GIL, so the control thread runs while
    they do."""
    cv2.setNumThreads(1)
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), VISION_NICE)
    except (AttributeError, OSError):           # not Linux: the process's priority for all its threads
        pass


class LatestWorker:
    """A thread that processes only the newest item handed to it."""

    def __init__(self, name: str, fn) -> None:
        self._fn, self._item, self._cv = fn, None, threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item) -> None:
        with self._cv:
            self._item = item
            self._cv.notify()

    def _run(self) -> None:
        background_priority()
        while True:
            with self._cv:
                while self._item is None and not self._stop:
                    self._cv.wait(0.5)
                if self._stop:
                    return
                item, self._item = self._item, None
            try:
                self._fn(item)
            except Exception:
                log.exception("%s failed on one item", self._thread.name)

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(1.0)


def frame_features(frame: DownwardFrame) -> tuple[Features, np.ndarray]:
    image = np.frombuffer(frame.image, np.uint8).reshape(frame.height_px, frame.width_px)
    return extract(image), np.radians([frame.roll_deg, frame.pitch_deg, frame.yaw_deg])


class LeaderFeatures:
    """Leader side: features of every own frame, published as FeatureSet."""

    def __init__(self, bus, keys, uav_id: int) -> None:
        self.uav_id = uav_id
        self.pub = bus.publisher(keys.features(uav_id), FeatureSet)
        self.worker = LatestWorker("features", self._process)
        bus.subscribe(keys.camera(uav_id), DownwardFrame, self.worker.put, inline=True)

    def _process(self, frame: DownwardFrame) -> None:
        feats, att = frame_features(frame)
        self.pub.put(FeatureSet(uav_id=self.uav_id, t_s=frame.t_s, roll_deg=frame.roll_deg,
                                pitch_deg=frame.pitch_deg, yaw_deg=frame.yaw_deg, keypoints_px=feats.keypoints_px,
                                descriptor_bytes=32, descriptors=feats.descriptors.tobytes()))

    def close(self) -> None:
        self.worker.stop()


class FollowerLocalizer:
    """Follower side: fixes from the two frames and the range, filtered into its position."""

    def __init__(self, bus, keys, uav_id: int, leader_id: int, out_dir: str | None, file_suffix: str = "",
                 fusion: FusionSettings = FusionSettings()) -> None:
        self.uav_id, self.leader_id = uav_id, leader_id
        self.leader_sets: deque[FeatureSet] = deque(maxlen=10)
        self.ranges: deque[UwbRange] = deque(maxlen=30)
        self.leader_state: UavState | None = None
        self.leader_prediction: PredictedTrajectory | None = None
        self.fixes: deque[tuple[float, RelativeFix]] = deque()
        self.fusion, self.filter = fusion, RelativeFilter(fusion)
        self.down_m: float | None = None              # filtered height difference, follower - leader
        self.height_bias_m: float | None = None       # the estimates' height difference less the measured one
        self._estimated_down: deque[tuple[float, float]] = deque(maxlen=200)   # (t, follower - leader by estimates)
        self._step_lead: tuple[float, tuple[np.ndarray, np.ndarray] | None] = (-1.0, None)
        self._paired: deque[float] = deque(maxlen=20)
        self.cam: DownwardCamera | None = None
        self._lock = threading.Lock()
        out = Path(out_dir) if out_dir else None
        self._fixes_log = CsvLog(out / f"relloc{file_suffix}.csv", RELLOC_COLUMNS, 1) if out else None
        self._fused_log = CsvLog(out / f"localization{file_suffix}.csv", FUSED_COLUMNS) if out else None
        self.own: deque[tuple[float, Features, np.ndarray]] = deque(maxlen=10)
        self.worker = LatestWorker("relloc", self._process)
        bus.subscribe(keys.camera(uav_id), DownwardFrame, self.worker.put, inline=True)
        bus.subscribe(keys.features(leader_id), FeatureSet, self._on_leader_set, inline=True)
        bus.subscribe(keys.uwb(uav_id), UwbRange, self.ranges.append, inline=True)

    def note_leader_state(self, s: UavState) -> None:
        self.leader_state = s

    def note_own_height(self, t_s: float, down_m: float) -> None:
        """This step's altitude estimate, against the leader's at the same time: what each
        fix's measured height difference is compared with."""
        s = self.leader_state
        if s is not None and abs(t_s - s.t_s) <= LEADER_STATE_MAX_AGE_S:
            self._estimated_down.append((t_s, down_m - (s.down_m + s.vd_m_s * (t_s - s.t_s))))

    def _estimated_down_at(self, t_s: float) -> float | None:
        h = self._estimated_down
        if not h or not h[0][0] - 0.1 <= t_s <= h[-1][0] + 0.1:
            return None
        return float(np.interp(t_s, [t for t, _ in h], [d for _, d in h]))

    def _fold_height(self, t_fix: float, measured_down_m: float) -> None:
        """The measured height difference low-passed, and the estimates' bias against it
        taken at the fix's own time (a bias drifts slowly; the UAVs' climbs do not enter it)."""
        g = self.fusion.down_gain
        self.down_m = measured_down_m if self.down_m is None else self.down_m + g * (measured_down_m - self.down_m)
        estimated = self._estimated_down_at(t_fix)
        if estimated is not None:
            sample = estimated - measured_down_m
            b = self.height_bias_m
            self.height_bias_m = sample if b is None else b + g * (sample - b)

    def note_leader_prediction(self, p: PredictedTrajectory) -> None:
        self.leader_prediction = p

    def _on_leader_set(self, s: FeatureSet) -> None:
        self.leader_sets.append(s)
        self.worker.put(s)                     # pair it with an own frame already processed

    def _process(self, item) -> None:
        """An own frame (extract, then pair) or a leader feature set (pair): whichever
        of the two arrives second makes the fix."""
        if isinstance(item, DownwardFrame):
            self.cam = DownwardCamera(item.width_px, item.height_px, item.hfov_deg)
            feats, att = frame_features(item)
            self.own.append((item.t_s, feats, att))
            t = item.t_s
        else:
            t = item.t_s
        own = min(self.own, key=lambda o: abs(o[0] - t), default=None)
        leader = min(self.leader_sets, key=lambda s: abs(s.t_s - t), default=None)
        if own is None or leader is None or abs(own[0] - leader.t_s) > PAIR_TOLERANCE_S:
            return
        if own[0] in self._paired:
            return
        self._paired.append(own[0])
        self._fix(own, leader)

    def _fix(self, own: tuple[float, Features, np.ndarray], leader: FeatureSet) -> None:
        t_s, mine, att_f = own
        rng = min((r for r in self.ranges if {r.uav_a, r.uav_b} == {self.uav_id, self.leader_id}),
                  key=lambda r: abs(r.t_s - t_s), default=None)
        if rng is None or abs(rng.t_s - t_s) > RANGE_TOLERANCE_S:
            return
        lf = Features(leader.keypoints_px, np.frombuffer(leader.descriptors, np.uint8).reshape(-1, 32))
        a, b = match(lf, mine)
        att_l = np.radians([leader.roll_deg, leader.pitch_deg, leader.yaw_deg])
        fix = relative_position(self.cam, a, b, att_l, att_f, rng.range_m)
        with self._lock:
            self.fixes.append((t_s, fix))

    def update(self, t_s: float, own_velocity_ne: np.ndarray) -> str:
        """Move the relative filter to t_s and fold in the new fixes; the
        localization state. The leader's kinematics at t_s are kept for the step's
        ``position`` and ``record_fused`` (one lookup, one consistent value)."""
        lead = self.leader_at(t_s)
        self._step_lead = (t_s, lead)
        if lead is not None:
            self.filter.propagate(t_s, np.asarray(own_velocity_ne) - lead[1])
        with self._lock:
            fixes, self.fixes = list(self.fixes), deque()
        for t_fix, fix in fixes:
            if fix.valid:
                self._fold_height(t_fix, float(fix.rel_ned_m[2]))
            used = fix.valid and self.filter.fix(t_fix, horizontal_fix(fix.rel_ned_m, self.down_m))   # gate: jumps
            if self._fixes_log:
                self._fixes_log.row(f"{t_fix:.3f}", *map(float, fix.rel_ned_m), fix.matches, fix.inliers, int(used))
        return self.filter.state(t_s) if lead is not None else "gnss"

    def leader_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The leader's estimated position and velocity at t_s: from its prediction
        (it knows its own accelerations), else extrapolated from its latest state."""
        p = self.leader_prediction
        if p is not None:
            found = prediction_at(p.t0_s, p.dt_s, p.states, t_s)
            if found is not None:
                return found
        s = self.leader_state
        if s is None or abs(t_s - s.t_s) > LEADER_STATE_MAX_AGE_S:
            return None
        dt = t_s - s.t_s
        return np.array([s.north_m + s.vn_m_s * dt, s.east_m + s.ve_m_s * dt]), np.array([s.vn_m_s, s.ve_m_s])

    def position(self, t_s: float) -> np.ndarray | None:
        """The follower's position in the leader's frame of reference: the leader's
        estimate plus the filtered relative position (None if either is missing)."""
        lead = self._lead_of_step(t_s)
        return None if lead is None or self.filter.r is None else lead[0] + self.filter.r

    def record_fused(self, t_s: float, own_ne: np.ndarray, source: str) -> None:
        """The relative position the controller flies on: own estimate minus the
        leader's, both at t_s."""
        lead = self._lead_of_step(t_s)
        if self._fused_log is None or lead is None:
            return
        rel = own_ne - lead[0]
        down = math.nan if self.down_m is None else float(self.down_m)
        pair = {self.uav_id, self.leader_id}
        recent = [r.range_m for r in list(self.ranges) if {r.uav_a, r.uav_b} == pair and 0 <= t_s - r.t_s <= UWB_WINDOW_S]
        uwb = float(np.mean(recent)) if recent else math.nan
        self._fused_log.row(f"{t_s:.3f}", float(rel[0]), float(rel[1]), LOCALIZATION.index(source), down, uwb)

    def _lead_of_step(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        cached_t, lead = self._step_lead
        return lead if cached_t == t_s else self.leader_at(t_s)

    def close(self) -> None:
        self.worker.stop()
        for log_file in (self._fixes_log, self._fused_log):
            if log_file:
                log_file.close()

