"""Relative localization inside the agents: the leader publishes the features of its
downward frames; the follower pairs them with its own frame of the same time and
the UWB range, computes fixes on its own thread, and turns them into a correction
of its GNSS-like position (the estimated bias of its navigation solution against
the leader's position plus the relative fix), so that its position, and with it the
formation, is as precise as the relative geometry.
"""
from __future__ import annotations

import csv
import logging
import math
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.downward_camera import DownwardCamera
from protocol.messages import DownwardFrame, FeatureSet, UavState, UwbRange

from .relative_pose import Features, RelativeFix, extract, match, relative_position

log = logging.getLogger(__name__)
PAIR_TOLERANCE_S = 0.03        # frames farther apart in time are not paired
RANGE_TOLERANCE_S = 0.12
RELLOC_COLUMNS = ["t_s", "rel_north_m", "rel_east_m", "rel_down_m", "matches", "inliers", "valid"]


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


@dataclass
class Correction:
    bias_ne: np.ndarray | None = None
    last_valid_t: float = -1e9


class FollowerLocalizer:
    """Follower side: fixes from the two frames and the range; a correction for GNSS."""

    def __init__(self, bus, keys, uav_id: int, leader_id: int, out_dir: str | None,
                 gain: float = 0.2) -> None:
        self.uav_id, self.leader_id, self.gain = uav_id, leader_id, gain
        self.leader_sets: deque[FeatureSet] = deque(maxlen=10)
        self.ranges: deque[UwbRange] = deque(maxlen=30)
        self.leader_states: deque[UavState] = deque(maxlen=200)
        self.own_nav: deque[tuple[float, float, float]] = deque(maxlen=400)
        self.fixes: deque[tuple[float, RelativeFix]] = deque()
        self.correction = Correction()
        self._paired: deque[float] = deque(maxlen=20)
        self.previous: np.ndarray | None = None
        self.cam: DownwardCamera | None = None
        self._lock = threading.Lock()
        self._csv = None
        if out_dir:
            path = Path(out_dir) / "relloc.csv"
            self._file = open(path, "w", newline="")
            self._csv = csv.writer(self._file)
            self._csv.writerow(RELLOC_COLUMNS)
        self.own: deque[tuple[float, Features, np.ndarray]] = deque(maxlen=10)
        self.worker = LatestWorker("relloc", self._process)
        bus.subscribe(keys.camera(uav_id), DownwardFrame, self.worker.put, inline=True)
        bus.subscribe(keys.features(leader_id), FeatureSet, self._on_leader_set, inline=True)
        bus.subscribe(keys.uwb(uav_id), UwbRange, self.ranges.append, inline=True)

    def note_leader_state(self, s: UavState) -> None:
        self.leader_states.append(s)

    def note_own_navigation(self, t_s: float, north_m: float, east_m: float) -> None:
        self.own_nav.append((t_s, north_m, east_m))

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
        fix = relative_position(self.cam, a, b, att_l, att_f, rng.range_m, self.previous)
        if fix.valid:
            self.previous = fix.rel_ned_m
        if self._csv:
            self._csv.writerow([f"{t_s:.3f}", *(f"{v:.4f}" for v in fix.rel_ned_m), fix.matches,
                                fix.inliers, int(fix.valid)])
            self._file.flush()
        with self._lock:
            self.fixes.append((t_s, fix))

    def update(self, t_now: float) -> str:
        """Fold new fixes into the correction; the localization state."""
        with self._lock:
            fixes, self.fixes = list(self.fixes), deque()
        for t_fix, fix in fixes:
            if not fix.valid:
                continue
            lead = _at(self.leader_states, t_fix)
            own = _nav_at(self.own_nav, t_fix)
            if lead is None or own is None:
                continue
            sample = own - (lead + fix.rel_ned_m[:2])
            c = self.correction
            c.bias_ne = sample if c.bias_ne is None else c.bias_ne + self.gain * (sample - c.bias_ne)
            c.last_valid_t = t_fix
        age = t_now - self.correction.last_valid_t
        if self.correction.bias_ne is None or age > 30.0:
            self.correction.bias_ne = None
            return "gnss"
        return "relative" if age < 2.0 else "relative_degraded"

    def corrected(self, north_m: float, east_m: float) -> np.ndarray:
        b = self.correction.bias_ne
        p = np.array([north_m, east_m])
        return p if b is None else p - b

    def close(self) -> None:
        self.worker.stop()
        if self._csv:
            self._file.close()


def _interpolate(times: np.ndarray, north: np.ndarray, east: np.ndarray, t: float) -> np.ndarray | None:
    """(north, east) at time t, or None if t lies outside the record (0.2 s slack)."""
    if len(times) == 0 or t < times[0] - 0.2 or t > times[-1] + 0.2:
        return None
    return np.array([np.interp(t, times, north), np.interp(t, times, east)])


def _at(states: deque, t: float) -> np.ndarray | None:
    """The leader's estimated position at time t, from its published states."""
    return _interpolate(np.array([s.t_s for s in states]), np.array([s.north_m for s in states]),
                        np.array([s.east_m for s in states]), t)


def _nav_at(nav: deque, t: float) -> np.ndarray | None:
    """The follower's own navigation position at time t."""
    a = np.array(nav).reshape(-1, 3)
    return _interpolate(a[:, 0], a[:, 1], a[:, 2], t)
