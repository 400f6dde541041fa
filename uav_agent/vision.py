"""Relative localization's image work: the leader's features of its downward frames,
and the follower's fixes from its own frame, the leader's features of the same time
and the UWB range. Both publish what they make (FeatureSet, RelativeFixReport); the
follower's agent filters the fixes (:mod:`relative_localization`).

They run in a process of their own beside each agent (:mod:`vision_process`), or on
threads inside it (``mc-agent --vision thread``): the same parts on either bus.
"""
from __future__ import annotations

import logging
import os
import threading
from collections import deque

import cv2
import numpy as np

from protocol.downward_camera import DownwardCamera
from protocol.messages import DownwardFrame, FeatureSet, RelativeFixReport, Role, UwbRange

from .relative_pose import Features, RelativeFix, extract, match, relative_position

log = logging.getLogger(__name__)
PAIR_TOLERANCE_S = 0.03        # frames farther apart in time are not paired
RANGE_TOLERANCE_S = 0.12
VISION_NICE = 10               # below the control loop on a busy core


def background_priority(nice: int = VISION_NICE) -> None:
    """This thread ``nice`` below the process's others for the kernel's scheduler (Linux
    keeps a niceness per thread), and OpenCV without a thread pool of its own: images
    wait, control does not."""
    cv2.setNumThreads(1)
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    except (AttributeError, OSError):           # not Linux: the process's priority for all its threads
        pass


class LatestWorker:
    """A thread that processes only the newest item handed to it on each slot (a
    follower's own frame does not give way to the leader's features that came after
    it), in the order they were handed in."""

    def __init__(self, name: str, fn, nice: int = VISION_NICE) -> None:
        self._fn, self._items, self._cv, self._nice = fn, {}, threading.Condition(), nice
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item, slot: str = "") -> None:
        with self._cv:
            self._items[slot] = item
            self._cv.notify()

    def _run(self) -> None:
        background_priority(self._nice)
        while True:
            with self._cv:
                while not self._items and not self._stop:
                    self._cv.wait(0.5)
                if self._stop:
                    return
                items, self._items = list(self._items.values()), {}
            for item in items:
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

    def __init__(self, bus, keys, uav_id: int, nice: int = VISION_NICE) -> None:
        self.uav_id = uav_id
        self.pub = bus.publisher(keys.features(uav_id), FeatureSet)
        self.worker = LatestWorker("features", self._process, nice)
        bus.subscribe(keys.camera(uav_id), DownwardFrame, self.worker.put, inline=True)

    def _process(self, frame: DownwardFrame) -> None:
        feats, _ = frame_features(frame)
        self.pub.put(FeatureSet(uav_id=self.uav_id, t_s=frame.t_s, roll_deg=frame.roll_deg,
                                pitch_deg=frame.pitch_deg, yaw_deg=frame.yaw_deg, keypoints_px=feats.keypoints_px,
                                descriptor_bytes=32, descriptors=feats.descriptors.tobytes()))

    def close(self) -> None:
        self.worker.stop()


class FollowerFixes:
    """Follower side: an own frame paired with the leader's features of the same time
    and a UWB range of that time gives a fix, published as RelativeFixReport."""

    def __init__(self, bus, keys, uav_id: int, leader_id: int, nice: int = VISION_NICE) -> None:
        self.uav_id, self.leader_id = uav_id, leader_id
        self.leader_sets: deque[FeatureSet] = deque(maxlen=10)
        self.ranges: deque[UwbRange] = deque(maxlen=30)
        self.own: deque[tuple[float, Features, np.ndarray]] = deque(maxlen=10)
        self._paired: deque[float] = deque(maxlen=20)
        self.cam: DownwardCamera | None = None
        self.pub = bus.publisher(keys.relative_fix(uav_id), RelativeFixReport)
        self.worker = LatestWorker("relloc", self._process, nice)
        bus.subscribe(keys.camera(uav_id), DownwardFrame, lambda f: self.worker.put(f, "frame"), inline=True)
        bus.subscribe(keys.features(leader_id), FeatureSet, self._on_leader_set, inline=True)
        bus.subscribe(keys.uwb(uav_id), UwbRange, self.ranges.append, inline=True)

    def _on_leader_set(self, s: FeatureSet) -> None:
        if s.uav_id == self.leader_id:
            self.leader_sets.append(s)
            self.worker.put(s, "leader")           # pair it with an own frame already processed

    def _process(self, item: DownwardFrame | FeatureSet) -> None:
        """An own frame (extract, then pair) or a leader feature set (pair): whichever
        of the two arrives second makes the fix."""
        if isinstance(item, DownwardFrame):
            self.cam = DownwardCamera(item.width_px, item.height_px, item.hfov_deg)
            feats, att = frame_features(item)
            self.own.append((item.t_s, feats, att))
        t = item.t_s
        own = min(self.own, key=lambda o: abs(o[0] - t), default=None)
        leader = min(self.leader_sets.copy(), key=lambda s: abs(s.t_s - t), default=None)   # the bus appends
        if own is None or leader is None or abs(own[0] - leader.t_s) > PAIR_TOLERANCE_S or own[0] in self._paired:
            return
        self._paired.append(own[0])
        self._fix(own, leader)

    def _fix(self, own: tuple[float, Features, np.ndarray], leader: FeatureSet) -> None:
        t_s, mine, att_f = own
        rng = min((r for r in self.ranges if {r.uav_a, r.uav_b} == {self.uav_id, self.leader_id}),
                  key=lambda r: abs(r.t_s - t_s), default=None)
        if rng is None or abs(rng.t_s - t_s) > RANGE_TOLERANCE_S:
            no_range = RelativeFix(np.zeros(3), 0, 0, False, f"no UWB range within {RANGE_TOLERANCE_S:g} s")
            self.pub.put(fix_report(self.uav_id, self.leader_id, t_s, no_range))
            return
        lf = Features(leader.keypoints_px, np.frombuffer(leader.descriptors, np.uint8).reshape(-1, 32))
        a, b = match(lf, mine)
        att_l = np.radians([leader.roll_deg, leader.pitch_deg, leader.yaw_deg])
        self.pub.put(fix_report(self.uav_id, self.leader_id, t_s,
                                relative_position(self.cam, a, b, att_l, att_f, rng.range_m)))

    def close(self) -> None:
        self.worker.stop()


def fix_report(uav_id: int, leader_id: int, t_s: float, fix: RelativeFix) -> RelativeFixReport:
    n, e, d = map(float, fix.rel_ned_m)
    return RelativeFixReport(uav_id=uav_id, leader_id=leader_id, t_s=t_s, rel_north_m=n, rel_east_m=e, rel_down_m=d,
                             matches=fix.matches, inliers=fix.inliers, valid=fix.valid, reason=fix.reason,
                             yaw_correction_deg=fix.yaw_correction_deg)


def start_vision(bus, keys, uav_id: int, role: Role, leader_id: int | None,
                 nice: int = VISION_NICE) -> LeaderFeatures | FollowerFixes:
    """The image work of one agent, on ``bus``: a leader's features or a follower's fixes,
    ``nice`` below the control loop."""
    if role == Role.LEADER:
        return LeaderFeatures(bus, keys, uav_id, nice)
    return FollowerFixes(bus, keys, uav_id, leader_id, nice)
