"""The world loop: vehicles, autopilots, sensors, time (real, scaled or lockstep),
the ground-truth log and the zenoh side (UWB ranges, downward-camera frames)."""
from __future__ import annotations

import logging
import math
import select
import time
from collections import deque
from dataclasses import dataclass, field, replace
from threading import Event

import numpy as np
from pymavlink.dialects.v20 import common as mav

from protocol import px4
from protocol.downward_camera import DownwardCamera
from protocol.geodesy import PX4_SITL_HOME, LocalFrame, origin_at
from protocol.scene import Origin, Scene
from protocol.messages import DownwardFrame, FeatureSet, RelativeFixReport, UwbRange

from .autopilot import FASTEST_STREAM_S, Autopilot, AutopilotSettings, Capture, VehicleView
from .battery import Batteries, BatterySpec
from .camera import GroundRenderer
from .capture_camera import CaptureWriter
from .mavlink_link import UdpLink
from .quadrotor import QuadParams, QuadState, Quadrotors, euler_from_quat
from .sensors import NavigationNoise, NoiseSettings, Wind, uwb_ranges
from .truth_log import TruthLog

BIAS_WINDOW_S = 60.0           # captures.csv nav_error_m: the largest GNSS bias over this window
BATTERY_STEP_S = 0.1           # the packs drain at the power drawn, sampled this often

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimConfig:
    start_ne: tuple[tuple[float, float], ...]
    physics_hz: float = 500.0
    tick_s: float = 0.01                 # autopilot and link period
    speed: float = 1.0                   # sim seconds per wall second (not in lockstep)
    lockstep: bool = False
    lockstep_period_s: float = 0.05      # advance only when streamed-to vehicles answered
    lockstep_wait_s: float = 0.25        # wall-time bound of one lockstep wait
    port_offset: int = 0
    gcs_link: bool = True
    seed: int = 1
    noise: NoiseSettings = field(default_factory=NoiseSettings)
    autopilot: AutopilotSettings = field(default_factory=AutopilotSettings)
    quad: QuadParams = field(default_factory=QuadParams)
    camera: DownwardCamera = field(default_factory=DownwardCamera)
    camera_rate_hz: float = 5.0
    uwb_rate_hz: float = 10.0
    truth_rate_hz: float = 20.0
    out_dir: str | None = None
    signing_key: bytes | None = None     # MAVLink 2 signing on every link
    origin: Origin = PX4_SITL_HOME       # the mission frame's origin on the ground (the scene's origin)
    boot_stagger_s: float = 3.0          # vehicle N booted (N - 1) x this before the world's clock started
    team_phases: bool = True             # each team's streams on a phase of its own (False: all aligned)
    pad_heights_m: tuple[float, ...] = ()   # each vehicle's take-off pad above the ground (default 0)
    team_size: int = 2                   # the scene's views: UWB ranges within consecutive teams of this many
    battery: BatterySpec = field(default_factory=BatterySpec)
    battery_charge: float = 1.0          # every pack's charge at the start
    battery_rate_hz: float = 1.0
    scene: Scene | None = None           # its buildings: the capture camera's images (with out_dir)

    def pad_height_m(self, i: int) -> float:
        return self.pad_heights_m[i] if i < len(self.pad_heights_m) else 0.0


RTK_ACCURACY_M = 0.1            # a receiver stated this good horizontally reports an RTK fix


def with_receiver(settings: AutopilotSettings, noise: NoiseSettings) -> AutopilotSettings:
    """The autopilot's settings with its GNSS receiver's stated accuracy and fix type
    (GPS_RAW_INT) as the simulated error is."""
    h, v = noise.gnss_accuracy_m()
    fix = mav.GPS_FIX_TYPE_RTK_FIXED if h <= RTK_ACCURACY_M else mav.GPS_FIX_TYPE_3D_FIX
    return replace(settings, gnss_h_acc_m=max(h, 0.001), gnss_v_acc_m=max(v, 0.001), gnss_fix_type=fix)


class World:
    def __init__(self, cfg: SimConfig) -> None:
        self.cfg = cfg
        n = len(cfg.start_ne)
        self.rng = np.random.default_rng(cfg.seed)
        self.quads = Quadrotors(cfg.quad, QuadState.at_rest(np.asarray(cfg.start_ne, float)))
        self.quads.pad_down[:] = [-cfg.pad_height_m(i) for i in range(n)]
        self.quads.state.pos[:, 2] = self.quads.pad_down
        # each vehicle's EKF origin is where it stands at boot: its own local frame, as PX4's
        self.origins = [origin_at(cfg.origin, *cfg.start_ne[i], -cfg.pad_height_m(i)) for i in range(n)]
        frames = [LocalFrame.of(o, cfg.origin) for o in self.origins]
        self._rot = np.stack([f.rotation for f in frames])               # local -> mission, per vehicle
        self._off = np.stack([f.offset_m for f in frames])
        self._yaw_off = np.array([f.yaw_offset_rad for f in frames])
        self.nav = NavigationNoise(n, cfg.noise, self.rng)
        self.wind = Wind(n, cfg.noise, self.rng)
        self.batteries = Batteries(cfg.battery, cfg.quad, n, cfg.battery_charge)
        self._battery_t = 0.0
        self._battery_left_s = np.full(n, -1.0)
        self.swaps: list[int] = []                   # vehicles whose pack the operator asked to swap
        self.t_s = 0.0
        self.autopilots = [self._autopilot(i) for i in range(n)]
        self.log = TruthLog(cfg.out_dir) if cfg.out_dir else None
        self.captures = CaptureWriter(cfg.out_dir, cfg.scene, cfg.seed) if cfg.out_dir and cfg.scene else None
        self.lockstep_misses = 0
        self.lockstep_waits = 0
        self.vision_misses = 0
        self._vision_answered: dict[int, float] = {}       # vehicle index: its vision's newest frame answered
        self._vision_heard = Event()
        self._frames_out: dict[int, tuple[float, list[int]]] = {}   # team: the frames' time and vehicles
        self._local_views: list[VehicleView] = []
        self._next = {"truth": 0.0, "uwb": 0.0, "lockstep": 0.0, "battery": 0.0}
        self._bias_history: deque[np.ndarray] = deque(maxlen=int(BIAS_WINDOW_S * cfg.truth_rate_hz))
        self._renderer = None
        self._marks: dict[int, int] = {}
        self._cam_pubs, self._uwb_pubs, self._team_of = [], [], []
        self._frame_groups: list[list[int]] = []
        self._update_views()

    def attach_bus(self, bus, keys_of_vehicle: list) -> None:
        """Start publishing UWB ranges and camera frames on ``bus`` (may come late),
        each vehicle's under its own fleet's keys; UWB ranges only within a team (each
        fleet's vehicles in consecutive teams of the scene's views), each team's streams
        on its own phase."""
        fleets = [k.fleet for k in keys_of_vehicle]
        self._team_of = [(f, fleets[:i].count(f) // self.cfg.team_size) for i, f in enumerate(fleets)]
        self._cam_pubs = [bus.publisher(k.camera(i + 1), DownwardFrame) for i, k in enumerate(keys_of_vehicle)]
        self._uwb_pubs = [bus.publisher(k.uwb(i + 1), UwbRange) for i, k in enumerate(keys_of_vehicle)]
        if self.cfg.lockstep:
            for i, k in enumerate(keys_of_vehicle):
                heard = lambda msg, i=i: self._on_vision_answer(i, msg.t_s)
                bus.subscribe(k.features(i + 1), FeatureSet, heard, inline=True)
                bus.subscribe(k.relative_fix(i + 1), RelativeFixReport, heard, inline=True)
        self._phase_teams()           # last: the world's thread streams a team's frames once its group is there

    def _phase_teams(self) -> None:
        """Each team's vehicles stream telemetry and frames on a phase of its own, spread
        over the period (independent autopilots are not aligned, and agents sharing the
        cores then do not all wake in the same tick); within a team they stay on one
        instant, which keeps its images and captures together. In lockstep all are
        aligned: the world waits for every agent at each period's boundary anyway, and a
        setpoint must come back before the world goes on."""
        teams = list(dict.fromkeys(self._team_of))
        phases = len(teams) if self.cfg.team_phases and not self.cfg.lockstep else 1
        tick, frame_period = self.cfg.tick_s, 1.0 / max(self.cfg.camera_rate_hz, 1e-9)
        spread = lambda period, g: round(g % phases * period / phases / tick) * tick
        self._frame_groups = [[i for i, t in enumerate(self._team_of) if t == team] for team in teams]
        for g, vehicles in enumerate(self._frame_groups):
            self._next[f"camera{g}"] = self.t_s + spread(frame_period, g)
            for i in vehicles:
                self.autopilots[i].set_stream_phase(spread(FASTEST_STREAM_S, g))

    def _autopilot(self, i: int) -> Autopilot:
        c, host = self.cfg, "127.0.0.1"
        links = [UdpLink("offboard", (host, px4.autopilot_port(i, c.port_offset)),
                         (host, px4.offboard_port(i, c.port_offset)), i + 1, signing_key=c.signing_key)]
        if c.gcs_link:
            links.append(UdpLink("gcs", (host, px4.autopilot_gcs_port(i, c.port_offset)),
                                 (host, px4.gcs_port(c.port_offset)), i + 1, signing_key=c.signing_key))
        return Autopilot(i + 1, links, with_receiver(c.autopilot, c.noise),
                         on_capture=lambda cap, i=i: self._on_capture(i, cap),
                         origin=self.origins[i], boot_s=-i * c.boot_stagger_s)

    # ------------------------------------------------------------ the loop
    def run(self, stop: Event, sim_duration_s: float | None = None) -> None:
        wall0, sim0 = time.monotonic(), self.t_s
        end_s = None if sim_duration_s is None else self.t_s + sim_duration_s
        substeps = max(1, round(self.cfg.tick_s * self.cfg.physics_hz))
        dt = self.cfg.tick_s / substeps
        while not stop.is_set() and (end_s is None or self.t_s < end_s - 1e-9):
            self.poll(0.0)
            if self.cfg.lockstep and self.t_s + 1e-9 >= self._next["lockstep"]:
                if self._barrier(stop):
                    wall0, sim0 = time.monotonic(), self.t_s
                self._next["lockstep"] += self.cfg.lockstep_period_s
            self.step(dt, substeps)
            if not (self.cfg.lockstep and self._any_streaming()):
                self._pace(wall0 + (self.t_s - sim0) / self.cfg.speed)
            else:
                wall0, sim0 = time.monotonic(), self.t_s

    def step(self, dt: float, substeps: int) -> None:
        """One tick: autopilots decide, physics advances, sensors and links report."""
        vel_sp = np.zeros((len(self.autopilots), 3))
        yaw_sp = np.zeros(len(self.autopilots))
        for i, (ap, view) in enumerate(zip(self.autopilots, self._local_views)):
            vel_sp[i], yaw_sp[i] = ap.control(view, self.cfg.tick_s)
        vel_sp = np.einsum("nij,nj->ni", self._rot, vel_sp)               # into the mission frame
        yaw_sp = yaw_sp + self._yaw_off
        armed = np.array([ap.armed for ap in self.autopilots])
        self.quads.wind_m_s[:] = self.wind.step(self.cfg.tick_s)
        self.quads.step(dt, vel_sp, yaw_sp, armed, substeps)
        self.t_s = round(self.t_s + self.cfg.tick_s, 9)
        if self.t_s - self._battery_t >= BATTERY_STEP_S - 1e-9 or self.swaps:
            self._drain(armed)
        self.nav.step(self.cfg.tick_s)
        self._update_views()
        for ap, view in zip(self.autopilots, self._local_views):
            ap.telemetry(view)
        self._periodic()

    def _update_views(self) -> None:
        s = self.quads.state
        euler = euler_from_quat(s.quat)
        pos, vel, att = self.nav.position(s.pos), self.nav.velocity(s.vel), self.nav.attitude(euler)
        self._euler = euler
        self._nav_pos = pos
        self._nav_att = att
        # what each autopilot sees: its navigation solution in its own frame (PX4's local position)
        local = np.einsum("nji,nkj->nki", self._rot, np.stack([pos - self._off, vel], axis=1))
        att = att.copy()
        att[:, 2] -= self._yaw_off
        omega, ground = s.omega.copy(), s.on_ground.tolist()
        b, left = self.batteries, self._battery_left_s
        self._local_views = [VehicleView(self.t_s, local[i, 0], local[i, 1], att[i], omega[i], ground[i],
                                         float(b.charge[i]), float(b.voltage_v[i]), float(b.current_a[i]),
                                         float(b.used_mah[i]), float(left[i]))
                             for i in range(len(s.pos))]

    def _due(self, name: str, rate_hz: float) -> bool:
        if rate_hz <= 0 or self.t_s + 1e-9 < self._next[name]:
            return False
        self._next[name] = max(self._next[name] + 1.0 / rate_hz, self.t_s)
        return True

    def _periodic(self) -> None:
        s = self.quads.state
        if self.log and self._due("truth", self.cfg.truth_rate_hz):
            deg = np.degrees(self._euler)
            self._bias_history.append(np.linalg.norm(self.nav.pos_bias.value[:, :2], axis=1))
            for i in range(len(s.pos)):
                self.log.truth.write([self.t_s, i + 1, *s.pos[i].tolist(), *s.vel[i].tolist(),
                                      float(deg[i, 0]), float(deg[i, 1]), float(deg[i, 2] % 360.0)])
        if self.log and self._due("battery", self.cfg.battery_rate_hz):
            b = self.batteries
            for i in range(len(s.pos)):
                self.log.battery.write([self.t_s, i + 1, float(100 * b.charge[i]), float(b.voltage_v[i]),
                                        float(b.current_a[i])])
        if self._uwb_pubs and self._due("uwb", self.cfg.uwb_rate_hz):
            for i, j, r in uwb_ranges(s.pos, self.cfg.noise.uwb_white_m, self.rng):
                if self._team_of[i] != self._team_of[j]:
                    continue
                msg = UwbRange(t_s=self.t_s, uav_a=i + 1, uav_b=j + 1, range_m=r)
                self._uwb_pubs[i].put(msg)
                self._uwb_pubs[j].put(msg)
        for g, vehicles in enumerate(self._frame_groups):
            if self._due(f"camera{g}", self.cfg.camera_rate_hz):          # groups come with the bus
                if self.cfg.lockstep:
                    self._await_vision(g)
                sent = self._publish_frames(vehicles)
                if sent == vehicles:
                    self._frames_out[g] = (self.t_s, sent)

    def _publish_frames(self, vehicles: list[int]) -> list[int]:
        """Render and publish the vehicles' downward frames (those subscribed to and
        above 2 m); the vehicles sent one."""
        s, sent = self.quads.state, []
        for i in vehicles:
            pub = self._cam_pubs[i]
            if not pub.has_subscribers or s.pos[i, 2] > -2.0:
                continue
            sent.append(i)
            if self._renderer is None:
                self._renderer = GroundRenderer(self.cfg.camera, seed=self.cfg.seed)
            image = self._renderer.render(s.pos[i], self._euler[i])
            est = np.degrees(self._nav_att[i])
            pub.put(DownwardFrame(uav_id=i + 1, t_s=self.t_s, width_px=self.cfg.camera.width_px,
                                  height_px=self.cfg.camera.height_px, hfov_deg=self.cfg.camera.hfov_deg,
                                  roll_deg=float(est[0]), pitch_deg=float(est[1]), yaw_deg=float(est[2]),
                                  image=image.tobytes()))
            if self.log:
                deg = np.degrees(self._euler[i])
                self.log.camera.write([self.t_s, i + 1, *s.pos[i].tolist(), *map(float, deg)])
        return sent

    def _on_vision_answer(self, i: int, t_s: float) -> None:
        self._vision_answered[i] = max(t_s, self._vision_answered.get(i, -math.inf))
        self._vision_heard.set()

    def _await_vision(self, g: int) -> None:
        """Lockstep: before team ``g``'s next frames, wait until every vision it sent
        the last ones to (the whole team) answered them: the leader's features, each
        follower's fix. The visions are part of the vehicles' computers, which the world
        waits for, so their fixes keep the rate they have in real time however busy the
        machine. Bounded by the lockstep wait; a miss is counted."""
        sent = self._frames_out.pop(g, None)
        if sent is None:
            return
        t_s, vehicles = sent
        deadline = time.monotonic() + self.cfg.lockstep_wait_s
        while any(self._vision_answered.get(i, -math.inf) < t_s - 1e-9 for i in vehicles):
            left = deadline - time.monotonic()
            if left <= 0:
                self.vision_misses += 1
                return
            self._vision_heard.wait(min(left, 0.01))
            self._vision_heard.clear()

    def swap_refusal(self, i: int) -> str:
        """Why vehicle ``i``'s pack cannot be swapped now ('' if it can): only on the ground, disarmed."""
        if not 0 <= i < len(self.autopilots):
            return f"no vehicle {i + 1}"
        if self.autopilots[i].armed or not bool(self.quads.state.on_ground[i]):
            return f"vehicle {i + 1} is armed or in the air"
        return ""

    def _drain(self, armed: np.ndarray) -> None:
        """The packs over the time since their last step, at the power drawn now; then the swaps asked for."""
        b = self.batteries
        b.step(self.t_s - self._battery_t, self.quads.state, self.quads.wind_m_s, armed)
        self._battery_t = self.t_s
        self._swap_batteries()
        self._battery_left_s = b.charge * b.capacity_j / np.maximum(b.voltage_v * b.current_a, 1e-3)

    def _swap_batteries(self) -> None:
        """Every swap accepted (on the ground, disarmed, when asked): a vehicle armed since,
        within the tick, flies the new pack."""
        while self.swaps:
            i = self.swaps.pop()
            self.batteries.swap(i)
            log.info("vehicle %d: battery swapped at t=%.1f", i + 1, self.t_s)

    def _on_capture(self, i: int, cap: Capture) -> None:
        s = self.quads.state
        log.info("vehicle %d captured (sequence %d) at t=%.2f", i + 1, cap.sequence, cap.t_s)
        if self.log:
            yaw = math.degrees(self._euler[i, 2]) % 360.0
            nav_error = max(float(b[i]) for b in self._bias_history) if self._bias_history else 0.0
            self.log.captures.write([cap.sequence - 1, cap.t_s, i + 1, *s.pos[i].tolist(), yaw, nav_error])
            self.log.captures.flush()
        if self.captures is not None:
            self.captures.add(cap.sequence - 1, i + 1, cap.t_s, s.pos[i].copy(), self._euler[i].copy(),
                              self._nav_pos[i].copy(), self._nav_att[i].copy(), cap.gimbal_pitch_deg, s.vel[i].copy())

    # ------------------------------------------------------------ time and links
    def poll(self, timeout_s: float) -> None:
        """Handle every packet waiting (or arriving within ``timeout_s``)."""
        if timeout_s > 0:
            select.select([link for ap in self.autopilots for link in ap.links], [], [], timeout_s)
        for ap, view in zip(self.autopilots, self._local_views):
            for link in ap.links:
                for msg in link.receive():
                    ap.handle(msg, link, view)

    def _any_streaming(self) -> bool:
        return any(ap.streaming for ap in self.autopilots)

    def _barrier(self, stop: Event) -> bool:
        """Lockstep: wait until every streaming vehicle sent a setpoint since the last
        boundary (bounded; a miss is counted). Returns True if it waited at all."""
        waiting = [ap for ap in self.autopilots if ap.streaming and ap.sysid in self._marks]
        deadline = time.monotonic() + self.cfg.lockstep_wait_s
        if waiting:
            self.lockstep_waits += 1
        while waiting and not stop.is_set():
            if all(ap.setpoints_received > self._marks[ap.sysid] for ap in waiting):
                break
            left = deadline - time.monotonic()
            if left <= 0:
                self.lockstep_misses += 1
                break
            self.poll(min(left, 0.05))
        self._marks = {ap.sysid: ap.setpoints_received for ap in self.autopilots if ap.streaming}
        return bool(waiting)

    def _pace(self, wall_target: float) -> None:
        while True:
            left = wall_target - time.monotonic()
            if left <= 0:
                return
            self.poll(min(left, 0.02))

    def stats(self) -> dict:
        return {"t_s": self.t_s, "lockstep_waits": self.lockstep_waits, "lockstep_misses": self.lockstep_misses,
                "vision_misses": self.vision_misses,
                "rejected": {ap.sysid: dict(ap.rejected) for ap in self.autopilots},
                "bad_packets": {ap.sysid: sum(l.bad_packets for l in ap.links) for ap in self.autopilots},
                "unsigned_rejected": {ap.sysid: sum(l.unsigned_rejected for l in ap.links)
                                      for ap in self.autopilots}}

    def close(self) -> None:
        for ap in self.autopilots:
            for link in ap.links:
                link.close()
        if self.log:
            self.log.close()
        if self.captures is not None:
            self.captures.close()
