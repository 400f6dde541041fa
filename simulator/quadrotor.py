"""Nonlinear quadrotor dynamics and the autopilot's cascaded control for N vehicles
(in the spirit of the paper's reference [21], Quad-Sim).

World frame NED, body frame FRD. State per vehicle: position, velocity, attitude
quaternion (w, x, y, z; body to world), body rates, the four motor speeds, the
velocity loop's integrator and the autopilot's wind estimate. The controller cascades
velocity -> attitude -> body rates -> mixer, with a world-frame velocity command and a
yaw as input. The velocity loop's output is bounded by the acceleration limit; what the
estimated wind adds to the drag at the present velocity is fed forward on top, within
the tilt limit (the wind estimated from the accelerometers' aero force through the
airframe's drag model, as PX4's EKF2 does with EKF2_BCOEF/EKF2_MCOEF), so that wind
does not take the commanded speed and in still air the loop is as it always was.

The kernel is compiled with numba and steps every vehicle in one call: at two
vehicles numpy's per-call overhead would make the physics slower than the rest of
the system put together.
"""
from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np
from numba import njit

GRAVITY_M_S2 = 9.81
WIND_ESTIMATE_S = 3.0          # the autopilot's wind estimate (from its drag model) settles over this time
PAD_RADIUS_M = 3.0               # a raised take-off pad's extent around a vehicle's start


@dataclass(frozen=True)
class QuadParams:
    """A ~1.5 kg quadrotor (450 mm X frame) and its autopilot's gains: the one place
    every physical parameter lives."""
    mass_kg: float = 1.5
    inertia_x_kg_m2: float = 0.029
    inertia_y_kg_m2: float = 0.029
    inertia_z_kg_m2: float = 0.055
    arm_m: float = 0.225
    thrust_coeff_n_s2: float = 1.0e-5        # rotor thrust = k w^2
    torque_ratio_m: float = 0.016            # rotor yaw torque / thrust
    motor_speed_max_rad_s: float = 900.0     # ~8 N per rotor, thrust/weight ~2.2
    motor_time_const_s: float = 0.02
    drag_linear_n_s_m: float = 0.15
    drag_quadratic_n_s2_m2: float = 0.01
    vel_p_xy: float = 1.8                    # velocity loop (PX4 MPC_XY_VEL_P_ACC ...)
    vel_i_xy: float = 0.4
    vel_p_z: float = 4.0
    vel_i_z: float = 2.0
    speed_max_xy_m_s: float = 5.0            # paper Fig. 9 limits
    accel_max_xy_m_s2: float = 1.5
    speed_max_up_m_s: float = 3.0
    speed_max_down_m_s: float = 1.5
    tilt_max_rad: float = 0.6
    att_p_rp: float = 6.5                    # attitude loop (PX4 MC_ROLL_P ...)
    att_p_yaw: float = 2.8
    rate_p_rp: float = 25.0                  # rate loop, as angular acceleration per rad/s
    rate_p_yaw: float = 10.0
    rate_max_rp_rad_s: float = 3.8
    rate_max_yaw_rad_s: float = 1.6

    def packed(self) -> np.ndarray:
        """The parameters as the compiled kernel reads them (by the P_* indices, by name)."""
        return np.array(astuple(self), dtype=np.float64)


_INDEX = {f.name: i for i, f in enumerate(fields(QuadParams))}
(P_MASS, P_JX, P_JY, P_JZ, P_ARM, P_KT, P_KQ, P_WMAX, P_TAU, P_CLIN, P_CQUAD, P_KP_XY, P_KI_XY, P_KP_Z, P_KI_Z,
 P_VMAX_XY, P_AMAX_XY, P_VMAX_UP, P_VMAX_DOWN, P_TILT, P_KP_RP, P_KP_YAW, P_KR_RP, P_KR_YAW, P_RMAX_RP,
 P_RMAX_YAW) = (_INDEX[n] for n in (
    "mass_kg", "inertia_x_kg_m2", "inertia_y_kg_m2", "inertia_z_kg_m2", "arm_m", "thrust_coeff_n_s2",
    "torque_ratio_m", "motor_speed_max_rad_s", "motor_time_const_s", "drag_linear_n_s_m", "drag_quadratic_n_s2_m2",
    "vel_p_xy", "vel_i_xy", "vel_p_z", "vel_i_z", "speed_max_xy_m_s", "accel_max_xy_m_s2", "speed_max_up_m_s",
    "speed_max_down_m_s", "tilt_max_rad", "att_p_rp", "att_p_yaw", "rate_p_rp", "rate_p_yaw", "rate_max_rp_rad_s",
    "rate_max_yaw_rad_s"))


@dataclass
class QuadState:
    pos: np.ndarray            # (N, 3) NED m
    vel: np.ndarray            # (N, 3) m/s
    quat: np.ndarray           # (N, 4) w, x, y, z
    omega: np.ndarray          # (N, 3) body rad/s
    motor: np.ndarray          # (N, 4) rad/s
    vel_int: np.ndarray        # (N, 3) velocity-loop integrator
    on_ground: np.ndarray      # (N,) bool
    wind_est: np.ndarray       # (N, 2) m/s, the autopilot's estimate of the horizontal wind

    @classmethod
    def at_rest(cls, north_east: np.ndarray, yaw_rad: np.ndarray | None = None) -> "QuadState":
        n = len(north_east)
        pos = np.zeros((n, 3))
        pos[:, :2] = north_east
        yaw = np.zeros(n) if yaw_rad is None else np.asarray(yaw_rad, float)
        quat = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], -1)
        return cls(pos, np.zeros((n, 3)), quat, np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 3)),
                   np.ones(n, bool), np.zeros((n, 2)))

    def copy(self) -> "QuadState":
        return QuadState(*(a.copy() for a in (self.pos, self.vel, self.quat, self.omega, self.motor,
                                               self.vel_int, self.on_ground, self.wind_est)))


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body-to-world rotations of unit quaternions (N, 4)."""
    w, x, y, z = q.T
    r = np.empty((len(q), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r[:, 1, 0], r[:, 1, 1], r[:, 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r[:, 2, 0], r[:, 2, 1], r[:, 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return r


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw (rad, ZYX) of quaternions (N, 4); a few vehicles, so per row."""
    return np.array([(math.atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
                      -math.asin(min(max(2 * (x * z - w * y), -1.0), 1.0)),
                      math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))) for w, x, y, z in q.tolist()],
                    float).reshape(len(q), 3)


class Quadrotors:
    """N quadrotors with their inner control loops, stepped together."""

    def __init__(self, params: QuadParams, state: QuadState) -> None:
        self.params = params
        self.state = state
        self.wind_m_s = np.zeros((len(state.pos), 3))
        self.pad_ne = state.pos[:, :2].copy()         # each vehicle's take-off pad: its start
        self.pad_down = np.zeros(len(state.pos))       # the pad's height, as down (0: the ground)
        self._packed = params.packed()

    def step(self, dt: float, vel_sp: np.ndarray, yaw_sp: np.ndarray, armed: np.ndarray,
             substeps: int = 1) -> None:
        """Advance ``substeps`` steps of ``dt`` under velocity setpoints (N, 3) and yaws (N,)."""
        s = self.state
        _step(self._packed, dt, int(substeps), np.ascontiguousarray(vel_sp, np.float64),
              np.ascontiguousarray(yaw_sp, np.float64), np.ascontiguousarray(armed, np.bool_),
              self.wind_m_s, self.pad_ne, self.pad_down, s.pos, s.vel, s.quat, s.omega, s.motor, s.vel_int,
              s.on_ground, s.wind_est)


@njit(cache=True, fastmath=False)
def _step(prm, dt, substeps, vel_sp, yaw_sp, armed, wind, pad_ne, pad_down, pos, vel, quat, omega, motor, vel_int,
          ground, wind_est):
    mass, arm, kt, kq, wmax = prm[P_MASS], prm[P_ARM], prm[P_KT], prm[P_KQ], prm[P_WMAX]
    jx, jy, jz, tau_m, c_lin, c_quad = prm[P_JX], prm[P_JY], prm[P_JZ], prm[P_TAU], prm[P_CLIN], prm[P_CQUAD]
    kp_xy, ki_xy, kp_z, ki_z = prm[P_KP_XY], prm[P_KI_XY], prm[P_KP_Z], prm[P_KI_Z]
    vmax_xy, amax_xy, vmax_up, vmax_down = prm[P_VMAX_XY], prm[P_AMAX_XY], prm[P_VMAX_UP], prm[P_VMAX_DOWN]
    tilt_max, kp_rp, kp_yaw, kr_rp, kr_yaw = prm[P_TILT], prm[P_KP_RP], prm[P_KP_YAW], prm[P_KR_RP], prm[P_KR_YAW]
    rmax_rp, rmax_yaw = prm[P_RMAX_RP], prm[P_RMAX_YAW]
    a = arm / math.sqrt(2.0)
    tmax = kt * wmax * wmax
    k_motor = min(1.0, dt / tau_m)
    g = GRAVITY_M_S2
    k_wind = min(1.0, dt / WIND_ESTIMATE_S)
    for _ in range(substeps):
        for n in range(pos.shape[0]):
            qw, qx, qy, qz = quat[n, 0], quat[n, 1], quat[n, 2], quat[n, 3]
            r00 = 1 - 2 * (qy * qy + qz * qz); r01 = 2 * (qx * qy - qw * qz); r02 = 2 * (qx * qz + qw * qy)
            r10 = 2 * (qx * qy + qw * qz); r11 = 1 - 2 * (qx * qx + qz * qz); r12 = 2 * (qy * qz - qw * qx)
            r20 = 2 * (qx * qz - qw * qy); r21 = 2 * (qy * qz + qw * qx); r22 = 1 - 2 * (qx * qx + qy * qy)
            wx, wy, wz = omega[n, 0], omega[n, 1], omega[n, 2]
            # ---- velocity loop
            sx, sy, sz = vel_sp[n, 0], vel_sp[n, 1], vel_sp[n, 2]
            sxy = math.hypot(sx, sy)
            if sxy > vmax_xy:
                sx *= vmax_xy / sxy
                sy *= vmax_xy / sxy
            sz = min(max(sz, -vmax_up), vmax_down)
            ex, ey, ez = sx - vel[n, 0], sy - vel[n, 1], sz - vel[n, 2]
            if not armed[n]:
                vel_int[n, 0] = 0.0; vel_int[n, 1] = 0.0; vel_int[n, 2] = 0.0
            ax = kp_xy * ex + ki_xy * vel_int[n, 0]
            ay = kp_xy * ey + ki_xy * vel_int[n, 1]
            az = kp_z * ez + ki_z * vel_int[n, 2]
            axy = math.hypot(ax, ay)
            if armed[n] and not ground[n]:   # conditional integration: no wind-up in saturation
                if axy <= amax_xy:
                    vel_int[n, 0] = min(max(vel_int[n, 0] + dt * ex, -3.0), 3.0)
                    vel_int[n, 1] = min(max(vel_int[n, 1] + dt * ey, -3.0), 3.0)
                vel_int[n, 2] = min(max(vel_int[n, 2] + dt * ez, -3.0), 3.0)
            if axy > amax_xy:
                ax *= amax_xy / axy
                ay *= amax_xy / axy
            if armed[n] and not ground[n]:   # what the wind adds to the drag at this velocity, fed forward
                wx_e, wy_e = wind_est[n, 0], wind_est[n, 1]
                vx, vy, vz = vel[n, 0], vel[n, 1], vel[n, 2]
                s_w = math.sqrt((vx - wx_e) ** 2 + (vy - wy_e) ** 2 + vz * vz)
                s_0 = math.sqrt(vx * vx + vy * vy + vz * vz)
                cd_w, cd_0 = c_lin + c_quad * s_w, c_lin + c_quad * s_0
                ax += (cd_w * (vx - wx_e) - cd_0 * vx) / mass
                ay += (cd_w * (vy - wy_e) - cd_0 * vy) / mass
            else:
                wind_est[n, 0] = 0.0; wind_est[n, 1] = 0.0
            fx, fy, fz = mass * ax, mass * ay, min(mass * (az - g), -0.1 * mass * g)
            fxy, fxy_max = math.hypot(fx, fy), -fz * math.tan(tilt_max)
            if fxy > fxy_max:
                fx *= fxy_max / fxy
                fy *= fxy_max / fxy
            fn = math.sqrt(fx * fx + fy * fy + fz * fz)
            zx, zy, zz = -fx / fn, -fy / fn, -fz / fn
            # ---- attitude: desired frame from thrust direction and yaw
            cx, cy = math.cos(yaw_sp[n]), math.sin(yaw_sp[n])
            yx, yy, yz = zy * 0.0 - zz * cy, zz * cx - zx * 0.0, zx * cy - zy * cx
            yn = math.sqrt(yx * yx + yy * yy + yz * yz)
            yx /= yn; yy /= yn; yz /= yn
            xx, xy_, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
            # e = R_des^T R - R^T R_des, vee / 2
            m10 = yx * r00 + yy * r10 + yz * r20   # (R_des^T R)[1, 0]
            m01 = xx * r01 + xy_ * r11 + xz * r21
            m20 = zx * r00 + zy * r10 + zz * r20
            m02 = xx * r02 + xy_ * r12 + xz * r22
            m21 = zx * r01 + zy * r11 + zz * r21
            m12 = yx * r02 + yy * r12 + yz * r22
            erx, ery, erz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
            prx = min(max(-kp_rp * erx, -rmax_rp), rmax_rp)
            pry = min(max(-kp_rp * ery, -rmax_rp), rmax_rp)
            prz = min(max(-kp_yaw * erz, -rmax_yaw), rmax_yaw)
            # ---- rate loop and mixer
            tx = jx * kr_rp * (prx - wx) + (wy * jz * wz - wz * jy * wy)
            ty = jy * kr_rp * (pry - wy) + (wz * jx * wx - wx * jz * wz)
            tz = jz * kr_yaw * (prz - wz) + (wx * jy * wy - wy * jx * wx)
            coll = -(fx * r02 + fy * r12 + fz * r22)
            # rotors: FR(+a,+a,ccw) RL(-a,-a,ccw) FL(+a,-a,cw) RR(-a,+a,cw); tau_x = -y T, tau_y = x T
            t1 = 0.25 * (coll - tx / a + ty / a + tz / kq)
            t2 = 0.25 * (coll + tx / a - ty / a + tz / kq)
            t3 = 0.25 * (coll + tx / a + ty / a - tz / kq)
            t4 = 0.25 * (coll - tx / a - ty / a - tz / kq)
            cmds = (t1, t2, t3, t4)
            total = 0.0
            for i in range(4):
                w_cmd = math.sqrt(min(max(cmds[i], 0.0), tmax) / kt) if armed[n] else 0.0
                motor[n, i] += (w_cmd - motor[n, i]) * k_motor
            th1 = kt * motor[n, 0] ** 2; th2 = kt * motor[n, 1] ** 2
            th3 = kt * motor[n, 2] ** 2; th4 = kt * motor[n, 3] ** 2
            total = th1 + th2 + th3 + th4
            mtx = a * (-th1 + th2 + th3 - th4)
            mty = a * (th1 - th2 + th3 - th4)
            mtz = kq * (th1 + th2 - th3 - th4)
            # ---- rigid body
            vx_a, vy_a, vz_a = vel[n, 0] - wind[n, 0], vel[n, 1] - wind[n, 1], vel[n, 2] - wind[n, 2]
            sp_a = math.sqrt(vx_a * vx_a + vy_a * vy_a + vz_a * vz_a)
            cd = c_lin + c_quad * sp_a
            acx = (-r02 * total - cd * vx_a) / mass
            acy = (-r12 * total - cd * vy_a) / mass
            acz = (-r22 * total - cd * vz_a) / mass + g
            omega[n, 0] += dt * (mtx - (wy * jz * wz - wz * jy * wy)) / jx
            omega[n, 1] += dt * (mty - (wz * jx * wx - wx * jz * wz)) / jy
            omega[n, 2] += dt * (mtz - (wx * jy * wy - wy * jx * wx)) / jz
            vel[n, 0] += dt * acx; vel[n, 1] += dt * acy; vel[n, 2] += dt * acz
            if armed[n] and not ground[n]:
                # the wind as the drag model reads it from the accelerometers' aero force (the
                # autopilot's model is the airframe's here, so the reading is the horizontal wind)
                wind_est[n, 0] += k_wind * (wind[n, 0] - wind_est[n, 0])
                wind_est[n, 1] += k_wind * (wind[n, 1] - wind_est[n, 1])
            pos[n, 0] += dt * vel[n, 0]; pos[n, 1] += dt * vel[n, 1]; pos[n, 2] += dt * vel[n, 2]
            wx, wy, wz = omega[n, 0], omega[n, 1], omega[n, 2]
            dqw = 0.5 * (-qx * wx - qy * wy - qz * wz)
            dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
            dqy = 0.5 * (qw * wy - qx * wz + qz * wx)
            dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
            qw += dt * dqw; qx += dt * dqx; qy += dt * dqy; qz += dt * dqz
            qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            quat[n, 0], quat[n, 1], quat[n, 2], quat[n, 3] = qw / qn, qx / qn, qy / qn, qz / qn
            # ---- ground contact: the ground is z = 0, its pad z = pad_down within PAD_RADIUS_M of it
            dn, de = pos[n, 0] - pad_ne[n, 0], pos[n, 1] - pad_ne[n, 1]
            floor = pad_down[n] if dn * dn + de * de <= PAD_RADIUS_M * PAD_RADIUS_M else 0.0
            ground[n] = pos[n, 2] >= floor
            if ground[n] and vel[n, 2] >= 0.0:
                pos[n, 2] = floor
                vel[n, 0] = 0.0; vel[n, 1] = 0.0; vel[n, 2] = 0.0
                omega[n, 0] = 0.0; omega[n, 1] = 0.0; omega[n, 2] = 0.0
                yaw = math.atan2(2 * (quat[n, 0] * quat[n, 3] + quat[n, 1] * quat[n, 2]),
                                 1 - 2 * (quat[n, 2] ** 2 + quat[n, 3] ** 2))
                quat[n, 0], quat[n, 1], quat[n, 2], quat[n, 3] = math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)
