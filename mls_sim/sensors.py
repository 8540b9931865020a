"""Sensor models of the simulator: IMU, magnetometer, RTK GNSS, GNSS compass, timing, scanner.

Each model turns the truth (:class:`mls_sim.trajectory.TruthMotion`) and its scenario section into an
event stream of numpy arrays: stamps ``t_ns`` (the time base: UTC Unix ns derived from GPS time),
host receive times ``recv_ns`` (what the bag's log time holds) and the measured values. Times inside
the models are seconds since the scenario start (``t_s``). Every model draws from its own numpy
Generator stream, so a seed reproduces everything and cropping the duration keeps the prefix.
Units: SI (rad/s, m/s², tesla, metres); frames: base_link (FLU) for IMU and magnetometer, the
antenna's ENU for GNSS noise and the compass baseline, ``laser`` for scans.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from mls import contract
from mls.frames import boresight_matrix

from mls_sim.scene import Scene
from mls_sim.trajectory import TruthMotion

DEG = math.pi / 180.0
G0 = 9.80665
MU0_4PI = 1e-7

#: Independent random streams, one per noise process (index into the seed's SeedSequence).
#: Each stream draws in time order only, so a shorter --duration gives the same prefix of noise.
STREAMS = {"imu_white": 1, "imu_bias": 2, "mag": 3, "gnss": 4, "gnss_gm": 5, "gnss_latency": 6,
           "compass": 7, "timing": 8, "scan": 9, "mag_dipole": 10, "imu_bias_accel": 11,
           "compass_latency": 12, "scs_timing": 13, "scan_jitter": 14}


def rng(seed: int, name: str, *sub: int) -> np.random.Generator:
    """The Generator of one noise process for a seed (sub: e.g. a chunk index)."""
    return np.random.default_rng([int(seed), STREAMS[name], *map(int, sub)])


def gauss_markov(r: np.random.Generator, n: int, dt: float, sigma, tau: float, dim: int = 3,
                 x0: np.ndarray | None = None) -> np.ndarray:
    """First-order Gauss-Markov samples (n, dim), stationary σ, correlation time tau [s]."""
    sigma = np.broadcast_to(np.asarray(sigma, float), (dim,))
    phi = math.exp(-dt / tau)
    q = sigma * math.sqrt(max(0.0, 1.0 - phi * phi))
    x = sigma * r.standard_normal(dim) if x0 is None else np.asarray(x0, float)
    w = r.standard_normal((n, dim))
    out = np.empty((n, dim))
    if n == 0:
        return out
    # x_k = phi x_{k-1} + q w_k (k = 0..n-1, x_{-1} = x0), in blocks: within a block of length B the
    # recursion is x_{j} = phi^(j+1) x_start + sum_i phi^(j-i) e_i, a small lower-triangular product
    e = q * w
    B = 256
    j = np.arange(B)
    tri = np.tril(phi ** np.maximum(j[:, None] - j[None, :], 0).astype(float))
    powers = phi ** (j + 1.0)
    for s0 in range(0, n, B):
        blk = e[s0:s0 + B]
        m = len(blk)
        out[s0:s0 + m] = tri[:m, :m] @ blk + powers[:m, None] * x[None, :]
        x = out[s0 + m - 1]
    return out


def _grid(t_first: float, period: float, t_end: float) -> np.ndarray:
    n = int(math.floor((t_end - t_first) / period + 1e-9)) + 1
    return t_first + period * np.arange(max(n, 0))


def _epoch_grid(motion: TruthMotion, rate_hz: float, t_end: float, t_begin: float = 0.0) -> np.ndarray:
    """Multiples of 1/rate of the time base (GPS-aligned) in [t_begin, t_end], as t_s."""
    per_ns = int(round(1e9 / rate_hz))
    first = -(-(motion.start_ns + int(t_begin * 1e9)) // per_ns) * per_ns
    last = motion.start_ns + int(t_end * 1e9)
    if last < first:
        return np.zeros(0)
    return (np.arange(first, last + 1, per_ns, dtype=np.int64) - motion.start_ns) / 1e9


# --------------------------------------------------------------------------------------------
@dataclass
class ImuStream:
    t_ns: np.ndarray
    recv_ns: np.ndarray
    gyro: np.ndarray       # rad/s, base_link, mean over the interval ending at t_ns
    accel: np.ndarray      # m/s² specific force, base_link, mean over the interval
    interval_s: float
    gyro_bias: np.ndarray  # truth of the total bias (turn-on + instability), rad/s
    accel_bias: np.ndarray


def imu_stream(motion: TruthMotion, p: dict, timing: dict, duration_s: float, seed: int,
               noise: bool = True) -> ImuStream:
    """ADIS16488-class IMU synced by the bridge: sample intervals of 1/rate of the bridge clock
    (which runs ``bridge_drift_ppm`` fast), each the mean over its interval, stamped at its end."""
    dt = 1.0 / (p["rate_hz"] * (1.0 + timing["bridge_drift_ppm"] * 1e-6))
    t = _grid(dt, dt, duration_s)
    gyro, acc = motion.mean_imu(t, dt)
    n = len(t)
    gb = np.zeros((n, 3))
    ab = np.zeros((n, 3))
    if noise:
        rw = rng(seed, "imu_white")
        sg = p["gyro_arw_deg_rth"] * DEG / 60.0 / math.sqrt(dt)
        sa = p["accel_vrw_m_s_rth"] / 60.0 / math.sqrt(dt)
        white = rw.standard_normal((n, 6))
        rb = rng(seed, "imu_bias")
        turn_on = rb.standard_normal(6) * np.r_[[p["gyro_bias_turn_on_deg_h"] * DEG / 3600.0] * 3,
                                                [p["accel_bias_turn_on_mg"] * 1e-3 * G0] * 3]
        tau = p["bias_correlation_time_s"]
        gb = turn_on[:3] + gauss_markov(rb, n, dt, p["gyro_bias_instability_deg_h"] * DEG / 3600.0, tau)
        ab = turn_on[3:] + gauss_markov(rng(seed, "imu_bias_accel"), n, dt,
                                        p["accel_bias_instability_mg"] * 1e-3 * G0, tau)
        gyro = gyro + gb + sg * white[:, :3]
        acc = acc + ab + sa * white[:, 3:]
    t_ns = motion.ns(t)
    return ImuStream(t_ns, t_ns + int(round(p["latency_s"] * 1e9)), gyro, acc, dt, gb, ab)


# --------------------------------------------------------------------------------------------
@dataclass
class MagStream:
    t_ns: np.ndarray
    recv_ns: np.ndarray
    field_t: np.ndarray        # tesla, base_link
    earth_t: np.ndarray        # truth: the earth field part, base_link
    disturbance_t: np.ndarray  # truth: the IMU dipole part, base_link


def earth_field_enu(p: dict) -> np.ndarray:
    """Earth field at the site in ENU [T] from intensity, inclination (down positive), declination."""
    f, inc, dec = p["field_ut"] * 1e-6, p["inclination_deg"] * DEG, p["declination_deg"] * DEG
    return f * np.array([math.cos(inc) * math.sin(dec), math.cos(inc) * math.cos(dec), -math.sin(inc)])


def dipole_field(moment_am2: np.ndarray, r_m) -> np.ndarray:
    """Field [T] of a magnetic dipole (moment (..., 3) A m²) at offset r (3,) from it."""
    r = np.asarray(r_m, float)
    d = np.linalg.norm(r)
    rh = r / d
    m = np.asarray(moment_am2, float)
    return MU0_4PI * (3.0 * (m @ rh)[..., None] * rh - m) / d**3


def mag_stream(motion: TruthMotion, p: dict, timing: dict, duration_s: float, seed: int,
               noise: bool = True) -> MagStream:
    """HMC5883L-class magnetometer polled by the bridge: earth field rotated to base_link, plus the
    field of the IMU's dipole at the magnetometer's position (grows as 1/r³ near the IMU, its moment
    varies slowly), a hard-iron offset and white noise. The earth field is taken in map axes (the map
    and the local level frame differ by < 0.001° over a walk)."""
    dt = 1.0 / (p["rate_hz"] * (1.0 + timing["bridge_drift_ppm"] * 1e-6))
    t = _grid(dt, dt, duration_s)
    n = len(t)
    _, r_bmap = motion.pose(t)
    earth = np.einsum("nji,j->ni", r_bmap, earth_field_enu(p))
    m0 = np.asarray(p["dipole_am2"], float)
    scale = np.ones(n)
    if noise and p["dipole_variation_pct"] > 0:
        scale = 1.0 + gauss_markov(rng(seed, "mag_dipole"), n, dt, p["dipole_variation_pct"] / 100.0,
                                   p["dipole_variation_time_s"], dim=1)[:, 0]
    dist = dipole_field(m0[None] * scale[:, None], p["position_m"])
    field_t = earth + dist + np.asarray(p["hard_iron_ut"]) * 1e-6
    if noise:
        field_t = field_t + rng(seed, "mag").standard_normal((n, 3)) * p["noise_ut"] * 1e-6
    t_ns = motion.ns(t)
    return MagStream(t_ns, t_ns + int(round(p["latency_s"] * 1e9)), field_t, earth, dist)


# --------------------------------------------------------------------------------------------
@dataclass
class GnssStream:
    t_ns: np.ndarray           # epochs
    recv_ns: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_m: np.ndarray
    sigma_enu_m: np.ndarray    # (N, 3) reported 1-σ (E, N, U)
    fixed: np.ndarray          # bool: RTK fixed (else float)
    antenna_map: np.ndarray    # truth antenna position in map
    error_enu_m: np.ndarray    # truth error added (E, N, U at the antenna)


@dataclass
class CompassStream:
    t_ns: np.ndarray
    recv_ns: np.ndarray
    vec_enu_m: np.ndarray      # measured baseline, ENU at the primary antenna
    truth_enu_m: np.ndarray
    sigma_m: float
    rpy: np.ndarray            # (N, 3) angles of /gnss/heading (R_b^n, unobserved one = 0)
    rpy_var: np.ndarray        # (N, 3) variances [rad²]


def _in_windows(t: np.ndarray, wins: list[dict]) -> np.ndarray:
    m = np.zeros(len(t), bool)
    for w in wins:
        m |= (t >= w["start_s"]) & (t < w["end_s"])
    return m


def gnss_streams(motion: TruthMotion, p: dict, duration_s: float, seed: int,
                 noise: bool = True) -> tuple[GnssStream, CompassStream]:
    """RTK GNSS at the antenna (p + R_b^map lever arm) and the GNSS compass, on GPS-aligned epochs.
    Noise: white σ_h per horizontal axis and σ_v (float periods: their own σ), plus an optional
    Gauss-Markov part; outages drop epochs; delivered latency_min_s..latency_max_s after the epoch."""
    t = _epoch_grid(motion, p["rate_hz"], duration_s)
    keep = ~_in_windows(t, p["outages"])
    t = t[keep]
    n = len(t)
    pos, r_bmap = motion.pose(t)
    ant = pos + np.einsum("nij,j->ni", r_bmap, np.asarray(p["antenna_lever_arm_m"], float))
    origin = motion.origin
    lat0, lon0, _ = origin.map_to_geodetic(ant)
    r_n_map = origin.r_n_to_map(lat0, lon0)                       # R_map<-n at the antenna
    fl = _in_windows(t, p["float_periods"])
    sig = np.tile([p["sigma_h_m"], p["sigma_h_m"], p["sigma_v_m"]], (n, 1))
    for w in p["float_periods"]:
        m = (t >= w["start_s"]) & (t < w["end_s"])
        sig[m] = [w["sigma_h_m"], w["sigma_h_m"], w["sigma_v_m"]]
    err = np.zeros((n, 3))
    gm_sig = np.array([p["gm_sigma_h_m"], p["gm_sigma_h_m"], p["gm_sigma_v_m"]])
    if noise:
        err = rng(seed, "gnss").standard_normal((n, 3)) * sig
        if np.any(gm_sig > 0) and n:
            err += gauss_markov(rng(seed, "gnss_gm"), n, 1.0 / p["rate_hz"], gm_sig, p["gm_time_s"])
    meas = ant + np.einsum("nij,nj->ni", r_n_map, err)
    lat, lon, h = origin.map_to_geodetic(meas)
    rep = np.sqrt(sig**2 + gm_sig**2)
    rl = rng(seed, "gnss_latency")
    lat_s = rl.uniform(p["latency_min_s"], p["latency_max_s"], n) if noise else np.full(n, p["latency_min_s"])
    clat_s = np.clip(lat_s + (rng(seed, "compass_latency").uniform(0.0, 0.005, n) if noise else 0.0), 0.0, 0.2)
    t_ns = motion.ns(t)
    fix = GnssStream(t_ns, t_ns + np.round(lat_s * 1e9).astype(np.int64), lat, lon, h, rep, ~fl, ant, err)

    b = np.asarray(p["baseline_body_m"], float)
    truth = np.einsum("nji,njk,k->ni", r_n_map, r_bmap, b)        # R_n<-map R_b^map b
    sc = p["compass_sigma_m"]
    vec = truth + (rng(seed, "compass").standard_normal((n, 3)) * sc if noise else 0.0)
    rpy, var = heading_angles(vec, b, sc, p["heading_unobserved_sigma_deg"] * DEG)
    comp = CompassStream(t_ns, t_ns + np.round(clat_s * 1e9).astype(np.int64), vec, truth, sc, rpy, var)
    return fix, comp


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _nearest_zero(a, b):
    """Of two angle solutions, the one nearer zero (the level branch)."""
    a, b = _wrap(a), _wrap(b)
    return np.where(np.abs(a) <= np.abs(b), a, b)


def heading_angles(vec_enu: np.ndarray, b_body, sigma_m: float, unobs_sigma_rad: float):
    """The two body angles a baseline observes: R = Rz(yaw) Ry(pitch) Rx(roll) with the unobserved
    angle 0 such that R b̂ = v̂ (lateral baseline: roll and yaw; fore-aft: pitch and yaw).
    Returns rpy (N, 3) [rad] and their variances (N, 3) [rad²]."""
    b = np.asarray(b_body, float)
    L = np.linalg.norm(b)
    bh = b / L
    v = vec_enu / np.linalg.norm(vec_enu, axis=1, keepdims=True)
    n = len(v)
    rpy = np.zeros((n, 3))
    var = np.zeros((n, 3))
    lateral = abs(bh[1]) >= abs(bh[0])
    elev = np.arcsin(np.clip(v[:, 2], -1, 1))
    s_ang = sigma_m / L
    if lateral:
        r = math.hypot(bh[1], bh[2])
        dlt = math.atan2(bh[2], bh[1])
        asn = np.arcsin(np.clip(v[:, 2] / r, -1, 1))
        phi = _nearest_zero(asn - dlt, np.pi - asn - dlt)
        cx = bh[0]
        cy = bh[1] * np.cos(phi) - bh[2] * np.sin(phi)
        rpy[:, 0] = phi
        var[:, 0], var[:, 1] = s_ang**2, unobs_sigma_rad**2
    else:
        r = math.hypot(bh[0], bh[2])
        dlt = math.atan2(bh[2], bh[0])
        asn = np.arcsin(np.clip(v[:, 2] / r, -1, 1))
        th = _nearest_zero(dlt - asn, dlt - (np.pi - asn))
        cx = bh[0] * np.cos(th) + bh[2] * np.sin(th)
        cy = np.full(n, bh[1])
        rpy[:, 1] = th
        var[:, 1], var[:, 0] = s_ang**2, unobs_sigma_rad**2
    rpy[:, 2] = np.arctan2(v[:, 1], v[:, 0]) - np.arctan2(cy, cx)
    rpy[:, 2] = (rpy[:, 2] + np.pi) % (2 * np.pi) - np.pi
    var[:, 2] = (s_ang / np.maximum(np.cos(elev), 1e-3)) ** 2
    return rpy, var


# --------------------------------------------------------------------------------------------
@dataclass
class TimingStream:
    pps_ns: np.ndarray          # edge times (time base)
    pps_recv_ns: np.ndarray     # host receive of the bridge frame
    pps_stamp_ns: np.ndarray    # header.stamp = receive - modelled transport latency
    pps_index: np.ndarray       # n of 'pps:<n>' (GPS seconds of the edge)
    scs_ns: np.ndarray
    scs_recv_ns: np.ndarray
    scs_stamp_ns: np.ndarray
    scs_counter: np.ndarray     # rotation counter of 'scs:<counter>'


def scan_timing(p: dict, duration_s: float) -> tuple[np.ndarray, float]:
    """SCS edge times t_s of every rotation whose steps all fit in [0, duration] and the true
    rotation period P [s] (period_s (1 + drift_ppm 1e-6))."""
    P = p["period_s"] * (1.0 + p["drift_ppm"] * 1e-6)
    last_step = p["scs_phase_s"] + (contract.HOKUYO_STEPS - 1) * P / contract.HOKUYO_ARES
    t = _grid(p["first_scs_s"], P, duration_s - last_step)
    return t, P


def timing_stream(motion: TruthMotion, hokuyo: dict, timing: dict, leap_seconds: int, duration_s: float,
                  seed: int, noise: bool = True) -> TimingStream:
    """PPS edges at every GPS second and an SCS edge per scanner rotation, as the bridge reports
    them (host receive = edge + bridge latency + jitter)."""
    pps = _epoch_grid(motion, 1.0, duration_s)
    scs, _ = scan_timing(hokuyo, duration_s)

    def recv(t, r):
        j = r.standard_normal(len(t)) * timing["bridge_jitter_s"] if noise else 0.0
        lat = np.clip(timing["bridge_latency_s"] + j, 1e-4, None)
        return motion.ns(t) + np.round(lat * 1e9).astype(np.int64)

    tr = int(round(timing["transport_latency_s"] * 1e9))
    pps_ns, scs_ns = motion.ns(pps), motion.ns(scs)
    pr, sr = recv(pps, rng(seed, "timing")), recv(scs, rng(seed, "scs_timing"))
    gps_s = (pps_ns // 1_000_000_000) - 315_964_800 + leap_seconds
    counter = hokuyo["first_rotation"] + np.arange(len(scs))
    return TimingStream(pps_ns, pr, pr - tr, gps_s, scs_ns, sr, sr - tr, counter)


# --------------------------------------------------------------------------------------------
TRUTH_POINT_DTYPE = np.dtype({
    "names": ["x", "y", "z", "step", "surface_id", "incidence", "range_true"],
    "formats": ["<f8", "<f8", "<f8", "<u2", "<i4", "<f4", "<f4"],
    "offsets": [0, 8, 16, 24, 28, 32, 36],
    "itemsize": 40,
})


@dataclass
class ScanChunk:
    """Consecutive scans: stamps (step 0), receive times, ranges/intensities (n, 1081) float32, and
    the truth of every step (hit point in map, surface id, incidence [rad], true range)."""

    stamp_ns: np.ndarray
    recv_ns: np.ndarray
    ranges: np.ndarray
    intensities: np.ndarray
    hit_map: np.ndarray        # (n, 1081, 3)
    surface_id: np.ndarray     # (n, 1081) int
    incidence: np.ndarray      # (n, 1081) rad
    range_true: np.ndarray     # (n, 1081) inf where nothing is hit within max range
    period_s: float
    first_index: int = 0
    step_time_s: np.ndarray = field(default=None, repr=False)

    def truth_points(self, k: int) -> np.ndarray:
        """Structured array (TRUTH_POINT_DTYPE) of the returns of scan k of the chunk."""
        ok = np.isfinite(self.ranges[k])
        idx = np.flatnonzero(ok)
        out = np.zeros(len(idx), TRUTH_POINT_DTYPE)
        h = self.hit_map[k, idx]
        out["x"], out["y"], out["z"] = h[:, 0], h[:, 1], h[:, 2]
        out["step"] = idx
        out["surface_id"] = self.surface_id[k, idx]
        out["incidence"] = self.incidence[k, idx]
        out["range_true"] = self.range_true[k, idx]
        return out


def step_angles() -> np.ndarray:
    """a_i = (i - 540) 2π/1440 [rad] for i = 0..1080."""
    return (np.arange(contract.HOKUYO_STEPS) - contract.HOKUYO_AFRT) * 2 * np.pi / contract.HOKUYO_ARES


def range_sigma(d: np.ndarray, p: dict) -> np.ndarray:
    """σ of the range [m]: range_noise_m below the knee, growing by slope beyond it."""
    return p["range_noise_m"] + p["range_noise_slope_mm_per_m"] * 1e-3 * np.maximum(d - p["range_noise_knee_m"], 0.0)


def scanner_rays(motion: TruthMotion, t_s: np.ndarray, lever: np.ndarray, dir_b: np.ndarray):
    """Ray origins and unit directions in map at step times t_s (len = k * len(dir_b), step-major):
    origin = p(t) + R_b^map(t) lever, dir = R_b^map(t) dir_b (the truth pose at each step's time)."""
    from mls_sim._raycast_kernel import rays_kernel

    c = np.ascontiguousarray(motion.spline(t_s))
    o = np.empty((len(t_s), 3))
    d = np.empty((len(t_s), 3))
    rays_kernel(c, np.ascontiguousarray(lever, float), np.ascontiguousarray(dir_b, float), o, d)
    return o, d


def scan_chunks(motion: TruthMotion, scene: Scene, p: dict, calib: dict, duration_s: float, seed: int,
                noise: bool = True, scans_per_chunk: int = 40, every: int = 1) -> Iterator[ScanChunk]:
    """The Hokuyo UTM-30LX-EW: per rotation, 1081 steps, step i at t_scs + scs_phase_s + i P/1440,
    ray from the truth pose AT THAT TIME through the true calibration:
    origin = p(t) + R_b^map(t) Δ, dir = R_b^map(t) R_s^b (cos a_i, sin a_i, 0).
    No return (NaN) beyond max range, below min range or beyond max incidence.
    ``every`` > 1 simulates only every n-th rotation (quick statistics; noise then differs)."""
    scs, P = scan_timing(p, duration_s)
    scs = scs[::max(1, int(every))]
    a = step_angles()
    r_sb = boresight_matrix(*calib["boresight_deg"])
    dir_b = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1) @ r_sb.T      # (1081, 3) base_link
    lever = np.asarray(calib["lever_arm_m"], float)
    offs = p["scs_phase_s"] + np.arange(contract.HOKUYO_STEPS) * P / contract.HOKUYO_ARES
    max_inc = p["max_incidence_deg"] * DEG
    nstep = contract.HOKUYO_STEPS
    for c0 in range(0, len(scs), scans_per_chunk):
        ts = scs[c0:c0 + scans_per_chunk]
        n = len(ts)
        tt = (ts[:, None] + offs[None, :]).ravel()
        orig, dirs = scanner_rays(motion, tt, lever, dir_b)
        rng_t, sid, nrm = scene.raycast(orig, dirs, p["max_range_m"])
        cosi = -(nrm[:, 0] * dirs[:, 0] + nrm[:, 1] * dirs[:, 1] + nrm[:, 2] * dirs[:, 2])
        inc = np.arccos(np.clip(cosi, -1.0, 1.0))
        hit = np.isfinite(rng_t)
        ok = hit & (inc <= max_inc) & (rng_t >= p["min_range_m"])
        d = np.where(hit, rng_t, 0.0)
        ci = c0 // scans_per_chunk
        noise_n = rng(seed, "scan", ci, scans_per_chunk).standard_normal((n * nstep, 2))
        meas = d + (range_sigma(d, p) * noise_n[:, 0] if noise else 0.0)
        ok &= (meas <= p["max_range_m"]) & (meas >= p["min_range_m"])
        refl = np.array([s.reflectivity for s in scene.surfaces] + [0.0])[sid]
        inten = p["intensity_scale"] * refl * np.clip(cosi, 0, 1) / (1.0 + (d / 10.0) ** 2)
        if noise:
            inten = inten * (1.0 + p["intensity_noise_pct"] / 100.0 * noise_n[:, 1])
        ranges = np.where(ok, meas, np.nan).astype(np.float32).reshape(n, nstep)
        intens = np.where(ok, np.maximum(inten, 0.0), 0.0).astype(np.float32).reshape(n, nstep)
        hitp = np.where(hit[:, None], orig + dirs * d[:, None], np.nan)
        stamp = motion.ns(ts + p["scs_phase_s"])
        end = ts + offs[-1]
        jit = np.clip(rng(seed, "scan_jitter", ci, scans_per_chunk).standard_normal(n) * 0.0003, -0.001, 0.001) \
            if noise else 0.0
        recv = motion.ns(end + p["latency_s"] + jit)
        yield ScanChunk(stamp, recv, ranges, intens, hitp.reshape(n, nstep, 3), sid.reshape(n, nstep),
                        inc.reshape(n, nstep).astype(np.float32), rng_t.reshape(n, nstep), P, c0,
                        tt.reshape(n, nstep))
