"""Truth motion of base_link: a smooth walk and its exact derivatives, with the IMU's physics in ECEF.

The walk (scenario section ``walk``) is built as nominal samples on a fine grid (legs: stand, straight,
arc, turn on the spot; speed ramps and turns blended with quintic smoothsteps; the gait of a person
on top: step bobbing, lateral sway, surge, roll/pitch/yaw sway and vibration harmonics), then fitted
with one quintic interpolating B-spline of (x, y, z, roll, pitch, yaw). A calibration survey
(``walk.stations``) instead stands at given poses and moves smoothly between them
(:func:`station_walk`). The spline IS the truth:
positions, velocities and accelerations are its value and derivatives, exactly.

- Position: base_link origin in ``map`` (ENU at the map origin), metres.
- Attitude: R_b^map = Rz(yaw) Ry(pitch) Rx(roll) (the contract's convention, angles in radians).
- Time: seconds since the scenario's start epoch (``t_s``); stamps are start_ns + round(t_s 1e9).

Physics (the map frame is fixed to the earth): X_e = map_to_ecef(p), R_b^e = R_map^e R_b^map,
gyro ω_ib^b = ω_eb^b + R_e^b ω_ie^e, specific force f^b = R_e^b (a_e + 2 Ω×v_e − g_e(X_e)) with
g_e = R_n^e(B, L)·(0, 0, −γ(B, h)) (normal gravity, centrifugal part included).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.spatial.transform import Rotation

from mls import earth
from mls.earth import MapOrigin
from mls.frames import euler_rates_to_body_rates
from mls.trajectory import Trajectory

#: Padding of standing still before t = 0 and after the end [s] (sensor intervals start before 0).
PAD_S = 3.0


def smoothstep(x):
    """Quintic smoothstep S(x) = 6x^5 - 15x^4 + 10x^3 on [0, 1] (0 and 1 outside)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def _ramp_integral(x):
    """Integral of S from 0 to x (x in [0, 1])."""
    x = np.clip(x, 0.0, 1.0)
    return x**4 * (2.5 + x * (-3.0 + x))


def _run_distance(t, T, Ta, v):
    """Distance along a run of duration T with speed ramps of Ta at both ends (v top speed)."""
    t = np.clip(t, 0.0, T)
    s = v * Ta * _ramp_integral(t / Ta)
    s += v * np.clip(t - Ta, 0.0, T - 2 * Ta)
    tail = np.clip(t - (T - Ta), 0.0, Ta)
    s += v * Ta * (0.5 - _ramp_integral(1.0 - tail / Ta)) * (tail > 0)
    return s


def _run_speed(t, T, Ta, v):
    return v * np.minimum(smoothstep(t / Ta), smoothstep((T - t) / Ta)) * ((t >= 0) & (t <= T))


def station_walk(walk: dict) -> tuple[np.ndarray, np.ndarray, float]:
    """A calibration survey (``walk.stations``): stand at each station's pose for dwell_s, then move
    to the next one over its move_s (all six channels blended with the quintic smoothstep, yaw the
    short way round; no gait). The first station starts at t = 0 (its move_s is not used).
    Returns what :func:`nominal_walk` returns."""
    st = walk["stations"]
    poses = np.array([list(s["position_m"]) + [math.radians(a) for a in s["rpy_deg"]] for s in st], float)
    for k in range(1, len(poses)):     # yaw the short way round
        d = (poses[k, 5] - poses[k - 1, 5] + math.pi) % (2 * math.pi) - math.pi
        poses[k, 5] = poses[k - 1, 5] + d
    starts, t = [], 0.0
    for k, s in enumerate(st):
        if k:
            t += s["move_s"]
        starts.append(t)
        t += s["dwell_s"]
    duration = t
    dt = 1.0 / walk["grid_hz"]
    tg = np.arange(-PAD_S, duration + PAD_S + 0.5 * dt, dt)
    ch = np.repeat(poses[:1], tg.size, axis=0)
    for k in range(1, len(st)):
        t_move = starts[k] - st[k]["move_s"]
        f = smoothstep((tg - t_move) / st[k]["move_s"])[:, None]
        ch = np.where(tg[:, None] >= t_move, poses[k - 1] + f * (poses[k] - poses[k - 1]), ch)
    return tg, ch, duration


def nominal_walk(walk: dict) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample the walk on its grid: (t_s (M,), channels (M, 6) = x, y, z, roll, pitch, yaw, duration_s).
    With ``walk.stations`` the walk is a calibration survey (:func:`station_walk`)."""
    if walk.get("stations"):
        return station_walk(walk)
    v = walk["speed_mps"]
    Ta = walk["ramp_s"]
    legs = walk["legs"]
    # 1) piecewise plan: list of (t_start, t_end, kind, data)
    x0, y0 = walk["start_m"][0], walk["start_m"][1]
    psi = math.radians(walk["start_yaw_deg"])
    t = 0.0
    plan = []
    i = 0
    while i < len(legs):
        leg = legs[i]
        if leg["kind"] in ("straight", "arc"):
            run = []
            while i < len(legs) and legs[i]["kind"] in ("straight", "arc"):
                run.append(legs[i])
                i += 1
            L = sum(r["length_m"] for r in run)
            Ta_run = min(Ta, L / v)
            T = L / v + Ta_run
            # yaw along s, and x, y along s by quadrature on a fine s grid
            ds = 0.002
            s = np.linspace(0.0, L, max(2, int(math.ceil(L / ds)) + 1))
            yaw_s = np.full_like(s, psi)
            s0 = 0.0
            for r in run:
                if r["kind"] == "arc":
                    yaw_s += math.radians(r["turn_deg"]) * smoothstep((s - s0) / r["length_m"])
                s0 += r["length_m"]
            cx, cy = np.cos(yaw_s), np.sin(yaw_s)
            dx = np.concatenate([[0.0], np.cumsum(0.5 * (cx[1:] + cx[:-1]) * np.diff(s))])
            dy = np.concatenate([[0.0], np.cumsum(0.5 * (cy[1:] + cy[:-1]) * np.diff(s))])
            plan.append((t, t + T, "run", dict(T=T, Ta=Ta_run, s=s, x=x0 + dx, y=y0 + dy, yaw=yaw_s)))
            x0, y0, psi = x0 + dx[-1], y0 + dy[-1], float(yaw_s[-1])
            t += T
        elif leg["kind"] == "stand":
            plan.append((t, t + leg["duration_s"], "stand", dict(x=x0, y=y0, yaw=psi)))
            t += leg["duration_s"]
            i += 1
        else:  # turn on the spot
            d = math.radians(leg["turn_deg"])
            plan.append((t, t + leg["duration_s"], "turn", dict(x=x0, y=y0, yaw=psi, d=d)))
            psi += d
            t += leg["duration_s"]
            i += 1
    duration = t
    dt = 1.0 / walk["grid_hz"]
    tg = np.arange(-PAD_S, duration + PAD_S + 0.5 * dt, dt)
    X = np.full(tg.shape, x0)
    Y = np.full(tg.shape, y0)
    PSI = np.full(tg.shape, psi)
    W = np.zeros(tg.shape)       # walking factor 0..1 (speed / top speed)
    first = plan[0][3] if plan else dict(x=x0, y=y0, yaw=psi)
    before = tg < 0
    X[before], Y[before] = (first["x"][0], first["y"][0]) if plan and plan[0][2] == "run" else (first["x"], first["y"])
    PSI[before] = first["yaw"][0] if plan and plan[0][2] == "run" else first["yaw"]
    for ts, te, kind, d in plan:
        m = (tg >= ts) & (tg < te)
        tl = tg[m] - ts
        if kind == "stand":
            X[m], Y[m], PSI[m] = d["x"], d["y"], d["yaw"]
        elif kind == "turn":
            X[m], Y[m] = d["x"], d["y"]
            PSI[m] = d["yaw"] + d["d"] * smoothstep(tl / (te - ts))
        else:
            sd = _run_distance(tl, d["T"], d["Ta"], v)
            X[m] = np.interp(sd, d["s"], d["x"])
            Y[m] = np.interp(sd, d["s"], d["y"])
            PSI[m] = np.interp(sd, d["s"], d["yaw"])
            W[m] = _run_speed(tl, d["T"], d["Ta"], v) / v
    # 2) the gait on top, scaled by the walking factor (zero when standing)
    g = walk["gait"]
    f = g["step_hz"]
    ph2 = 2 * np.pi * f * tg          # step frequency
    ph1 = np.pi * f * tg              # stride (half step) frequency
    lat = W * g["sway_m"] * np.sin(ph1)
    fwd = W * g["surge_m"] * np.sin(ph2 + 0.7)
    Z = walk["ground_z_m"] + walk["height_m"] + W * g["bob_m"] * np.cos(ph2)
    R = math.radians(walk["roll_deg"]) + W * math.radians(g["roll_deg"]) * np.sin(ph1 + 0.4)
    P = (math.radians(walk["pitch_deg"]) + W * math.radians(g["lean_deg"])
         + W * math.radians(g["pitch_deg"]) * np.sin(ph2 + 1.1))
    YAW = PSI + W * math.radians(g["yaw_deg"]) * np.sin(ph1 + 2.0)
    for h in g["harmonics"]:
        k = h["multiple"]
        ph = np.pi * f * k * tg + h["phase_deg"] * np.pi / 180
        Z = Z + W * h["z_m"] * np.sin(ph)
        lat = lat + W * h["lateral_m"] * np.sin(ph + 0.3)
        R = R + W * math.radians(h["roll_deg"]) * np.sin(ph + 0.9)
        P = P + W * math.radians(h["pitch_deg"]) * np.sin(ph + 1.7)
        YAW = YAW + W * math.radians(h["yaw_deg"]) * np.sin(ph + 2.3)
    X = X + fwd * np.cos(PSI) - lat * np.sin(PSI)
    Y = Y + fwd * np.sin(PSI) + lat * np.cos(PSI)
    return tg, np.column_stack([X, Y, Z, R, P, YAW]), duration


@dataclass
class Kinematics:
    """Truth at instants t_s: map position/velocity/acceleration, rpy and rates, R_b^map, ω_eb^b."""

    t_s: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    rpy: np.ndarray
    rpy_dot: np.ndarray
    r_bmap: np.ndarray      # (N, 3, 3)
    omega_eb_b: np.ndarray  # body rate w.r.t. map = earth [rad/s], base_link axes


class TruthMotion:
    """The truth trajectory: a quintic spline of (x, y, z, roll, pitch, yaw) over t_s."""

    def __init__(self, spline: BSpline, origin: MapOrigin, start_ns: int, duration_s: float) -> None:
        self.spline = spline
        self.d1 = spline.derivative(1)
        self.d2 = spline.derivative(2)
        self.origin = origin
        self.start_ns = int(start_ns)
        self.duration_s = float(duration_s)
        self._r_map_e = origin.r_enu_to_ecef
        self._x0_e = origin.ecef

    @classmethod
    def from_walk(cls, walk: dict, origin: MapOrigin, start_ns: int) -> "TruthMotion":
        tg, ch, duration = nominal_walk(walk)
        return cls(make_interp_spline(tg, ch, k=5), origin, start_ns, duration)

    # --- time ---------------------------------------------------------------------------------
    def t_s(self, t_ns) -> np.ndarray:
        return (np.asarray(t_ns, np.int64) - self.start_ns) / 1e9

    def ns(self, t_s) -> np.ndarray:
        return self.start_ns + np.round(np.asarray(t_s, float) * 1e9).astype(np.int64)

    # --- pose ---------------------------------------------------------------------------------
    def pose(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(pos_map (N, 3), R_b^map (N, 3, 3)) at t_s (fast path for the scanner)."""
        c = self.spline(np.asarray(t_s, float))
        return c[:, :3], rpy_matrix(c[:, 3], c[:, 4], c[:, 5])

    def kinematics(self, t_s) -> Kinematics:
        t = np.atleast_1d(np.asarray(t_s, float))
        c, c1, c2 = self.spline(t), self.d1(t), self.d2(t)
        r, p = c[:, 3], c[:, 4]
        w = euler_rates_to_body_rates(r, p, c1[:, 3], c1[:, 4], c1[:, 5])
        return Kinematics(t, c[:, :3], c1[:, :3], c2[:, :3], c[:, 3:], c1[:, 3:],
                          rpy_matrix(c[:, 3], c[:, 4], c[:, 5]), w)

    def ideal_imu(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Instantaneous (gyro ω_ib^b [rad/s], specific force f^b [m/s²]) in base_link at t_s."""
        k = self.kinematics(t_s)
        r_me = self._r_map_e
        x_e = k.pos @ r_me.T + self._x0_e
        v_e = k.vel @ r_me.T
        a_e = k.acc @ r_me.T
        lat, lon, h = earth.ecef_to_geodetic(x_e)
        lat_r, lon_r = np.radians(lat), np.radians(lon)
        gam = earth.normal_gravity(lat_r, h)
        up_e = earth.rot_enu_to_ecef(lat_r, lon_r)[..., :, 2]
        g_e = -gam[:, None] * up_e
        om = np.array([0.0, 0.0, earth.OMEGA_IE])
        f_e = a_e + 2.0 * np.cross(om, v_e) - g_e
        r_be = r_me[None] @ k.r_bmap                        # R_b^e
        f_b = np.einsum("nji,nj->ni", r_be, f_e)            # R_e^b f_e
        gyro = k.omega_eb_b + np.einsum("nji,j->ni", r_be, om)
        return gyro, f_b

    def mean_imu(self, t_end_s, interval_s, nodes: int = 5) -> tuple[np.ndarray, np.ndarray]:
        """Mean gyro and specific force over [t_end - interval, t_end] (Gauss-Legendre quadrature).
        interval_s is a scalar or one value per sample."""
        te = np.asarray(t_end_s, float)
        dt = np.broadcast_to(np.asarray(interval_s, float), te.shape)
        xg, wg = np.polynomial.legendre.leggauss(nodes)
        tq = (te[:, None] - dt[:, None] * 0.5 * (1.0 - xg[None, :])).ravel()
        g, f = self.ideal_imu(tq)
        w = 0.5 * wg
        return (g.reshape(len(te), nodes, 3) * w[None, :, None]).sum(1), \
               (f.reshape(len(te), nodes, 3) * w[None, :, None]).sum(1)

    # --- the shared type ----------------------------------------------------------------------
    def trajectory(self, t_ns, label: str = "truth") -> Trajectory:
        """mls.trajectory.Trajectory at the given stamps: pos_map, att_bn = R_n←map R_b^map, vel_map."""
        t_ns = np.asarray(t_ns, np.int64)
        k = self.kinematics(self.t_s(t_ns))
        lat, lon, _ = self.origin.map_to_geodetic(k.pos)
        r_map_n = self.origin.r_n_to_map(lat, lon)
        att_bn = Rotation.from_matrix(np.swapaxes(r_map_n, -1, -2) @ k.r_bmap)
        return Trajectory(t_ns, self.origin, k.pos, att_bn, vel_map=k.vel, label=label)


def rpy_matrix(roll, pitch, yaw) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), vectorized: (N, 3, 3)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    m = np.empty(np.shape(roll) + (3, 3))
    m[..., 0, 0] = cy * cp
    m[..., 0, 1] = cy * sp * sr - sy * cr
    m[..., 0, 2] = cy * sp * cr + sy * sr
    m[..., 1, 0] = sy * cp
    m[..., 1, 1] = sy * sp * sr + cy * cr
    m[..., 1, 2] = sy * sp * cr - cy * sr
    m[..., 2, 0] = -sp
    m[..., 2, 1] = cp * sr
    m[..., 2, 2] = cp * cr
    return m
