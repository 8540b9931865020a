"""The fusion filter core: an error-state EKF (unit quaternion attitude) of the IMU with RTK
positions, the GNSS-compass baseline, magnetometer heading and zero-velocity updates, with
delayed measurements applied at their own epoch and a causal (or fixed-lag) output on a fixed
grid of the time base. No ROS: plain numbers in, plain numbers out.

Usage (live node or offline replay, both in arrival order)::

    f = FusionFilter(params)                       # mls_fusion.params.params_from_system(system)
    f.add_imu(t_ns, gyro_rad_s, accel_m_s2)        # mean rate/specific force over (t_prev, t_ns], base_link FLU
    f.add_gnss(t_ns, lat_deg, lon_deg, h_m, cov_enu_m2)  # primary antenna, its own epoch
    f.add_baseline(t_ns, vec_enu_m, cov_enu_m2)    # primary -> secondary antenna in ENU
    f.add_mag(t_ns, field_t)                       # tesla, base_link
    for out in f.poll_outputs(): ...               # FusionOutput on the grid (multiples of 10 ms)

Stamps are int ns of the time base. Frames: n = ENU at the current position, b = base_link (FLU).
Measurements are queued at their epochs and IMU samples buffered; the filter integrates up to the
newest sample whenever a grid output falls due (so at 100 Hz whatever the IMU rate). The result does
not depend on how the calls are split, so a replay of the same calls gives the same outputs exactly.
Bad inputs (NaN, time going backwards, duplicates, out-of-range values, impossible covariances,
measurements older than ``history_s``) are dropped and counted in :attr:`FusionFilter.counters`.
"""
from __future__ import annotations

import bisect
import math
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.special import chdtri

from mls.earth import MapOrigin, radii
from mls.errors import MlsError
from mls_fusion import kernels as K
from mls_fusion import models as M
from mls_fusion.output import origin_frame
from mls_fusion.params import FusionParams
from mls_fusion.state import make_state

NX, NE, NW = K.NX, K.NE, K.NW
_I21 = np.eye(NE)
_BIG = np.iinfo(np.int64).max // 4


class FusionError(MlsError):
    """The filter was used wrongly (e.g. initialized twice, or output asked before it started)."""


class FusionOutput:
    """One pose on the output grid, a view of one output row (layout: mls_fusion.kernels O_*).

    Position of base_link (geodetic and, with an origin, map ENU), velocity in ENU (n) [m/s] and in
    base_link, attitude R_b^n and R_b^map as quaternions (x, y, z, w), covariances [m^2] of the ENU
    position and [rad^2] of the n-frame attitude error (R_true = Exp(dtheta) R_est), the 6x6 pose
    covariance of /odometry (position ENU, attitude error in map axes), biases."""

    __slots__ = ("t_ns", "row", "has_map")

    def __init__(self, t_ns: int, row: np.ndarray, has_map: bool) -> None:
        self.t_ns = t_ns
        self.row = row
        self.has_map = has_map

    lat_deg = property(lambda self: float(self.row[K.O_LAT]))
    lon_deg = property(lambda self: float(self.row[K.O_LON]))
    h_m = property(lambda self: float(self.row[K.O_H]))
    vel_enu = property(lambda self: self.row[K.O_VEL])
    quat_bn_xyzw = property(lambda self: self.row[K.O_QBN])
    vel_body = property(lambda self: self.row[K.O_VBODY])
    rate_body = property(lambda self: self.row[K.O_WBODY])
    cov_pos = property(lambda self: self.row[K.O_COVPOS].reshape(3, 3))
    cov_att = property(lambda self: self.row[K.O_COVATT].reshape(3, 3))
    gyro_bias = property(lambda self: self.row[K.O_BG])
    accel_bias = property(lambda self: self.row[K.O_BA])
    pos_map = property(lambda self: self.row[K.O_POS] if self.has_map else None)
    quat_bmap_xyzw = property(lambda self: self.row[K.O_QBMAP] if self.has_map else None)
    cov_pose_map = property(lambda self: self.row[K.O_COV6].reshape(6, 6) if self.has_map else None)

    @property
    def rpy_deg(self) -> np.ndarray:
        return Rotation.from_quat(self.quat_bn_xyzw).as_euler("xyz", degrees=True)


class _Grow:
    """Growing contiguous buffers with a head that can be dropped."""

    def __init__(self, shapes: dict, cap: int = 1024):
        self.shapes = shapes
        self.arr = {k: np.zeros((cap,) + s[0], dtype=s[1]) for k, s in shapes.items()}
        self.n = 0

    def reserve(self, extra: int) -> None:
        need = self.n + extra
        cap = len(next(iter(self.arr.values())))
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for k, a in self.arr.items():
            b = np.zeros((new,) + a.shape[1:], dtype=a.dtype)
            b[:self.n] = a[:self.n]
            self.arr[k] = b

    def drop_head(self, m: int) -> None:
        if m <= 0:
            return
        for a in self.arr.values():
            a[:self.n - m] = a[m:self.n]
        self.n -= m


class FusionFilter:
    """The error-state EKF with delayed-measurement re-processing and grid outputs.

    ``keep_history``: keep every smoother node and every final grid state for an RTS pass
    (offline; see :func:`mls_fusion.smoother.smooth`); ``keep_outputs``: keep every published
    output for :meth:`forward_records` (default: as keep_history)."""

    def __init__(self, params: FusionParams | None = None, origin: MapOrigin | None = None,
                 keep_history: bool = False, keep_outputs: bool | None = None) -> None:
        self.p = params or FusionParams()
        self.origin = origin
        self.keep_history = keep_history
        #: keep every published output (offline); live keeps the last ~100 s for output_at()
        self.keep_outputs = keep_history if keep_outputs is None else keep_outputs
        self.prm = self.p.prm_vector()
        # the smoother transition (Phi between smoother nodes) is only kept for RTS or fixed lag
        self.prm[K.P_NEEDPHI] = 1.0 if (keep_history or self.p.output_lag_ns > 0) else 0.0
        self.grid = int(self.p.output_period_ns)
        self.rts_ns = int(self.p.smoother_node_ns)
        self.counters: dict[str, int] = {}
        self.nis: dict[str, list] = {}
        self._gate = {m: float(chdtri(m, 1.0 - self.p.gate_prob)) for m in (1, 2, 3)}
        self._gate_mag = float(chdtri(1, 1.0 - self.p.mag_gate_prob))
        # IMU buffer (absolute index = offset + local)
        self._imu = _Grow({"t": ((), np.int64), "dt": ((), np.int64), "dth": ((3,), float), "dv": ((3,), float)}, 4096)
        self._imu_off = 0
        self._t_imu_last: int | None = None
        self._t_imu_first: int = 0
        self._dt_nom: int | None = None
        self._last_rate = (np.zeros(3), np.zeros(3))
        # checkpoints (nodes) of the history window
        self._nodes = _Grow({"t": ((), np.int64), "x": ((NX,), float), "P": ((NE, NE), float),
                             "w": ((NW,), float), "phi": ((NE, NE), float), "k": ((), np.int64),
                             "rts": ((), np.bool_), "Pp": ((NE, NE), float), "dxu": ((NE,), float),
                             "upd": ((), np.bool_)}, 512)
        # live state
        self.x = np.zeros(NX)
        self.P = np.zeros((NE, NE))
        self.w = np.zeros(NW)
        self.phi = np.eye(NE)
        self.tk = np.zeros(2, np.int64)
        self.initialized = False
        # measurements: sorted list of (t_ns, seq, kind, payload)
        self._meas: list = []
        self._seq = 0
        self._seen: set = set()
        self._dirty: int | None = None
        self._cur_seq = 0
        self._last_epoch: dict[str, int] = {}
        #: stamp [ns] of the last accepted input per kind (imu, gnss, baseline, mag), for diagnostics
        self.last_input_ns: dict[str, int] = {}
        self._last_mag_used: int | None = None
        # outputs
        self._emitted_to = -_BIG        # last grid time emitted
        self._outbox: list = []          # (t, x, P9) records not yet polled
        self._orig_cache = None
        self._forward_t: list = []
        self._forward_x: list = []
        self._forward_P: list = []
        # final (committed) history for the smoother
        self.final_grid_t: list = []
        self.final_grid_x: list = []
        self.final_grid_P: list = []
        self.rts_t: list = []
        self.rts_x: list = []
        self.rts_Pf: list = []
        self.rts_Pp: list = []
        self.rts_phi: list = []
        self.rts_dxu: list = []
        # initialization aids
        self._fixes: list = []           # recent (t, lat, lon, h, cov)
        self._baselines: list = []       # recent (t, vec, cov)
        self._mags: list = []            # recent (t, field)
        self._zupt_next_check: int | None = None
        self._last_zupt_t = -_BIG
        self._last_zaru = -_BIG

    @classmethod
    def from_system(cls, system, keep_history: bool = False) -> "FusionFilter":
        """A filter with the parameters and map origin of a SystemConfig (mls.config)."""
        from mls_fusion.params import params_from_system

        return cls(params_from_system(system), system.map_origin, keep_history)

    @property
    def time_ns(self) -> int:
        """How far the filter has integrated the IMU (int ns of the time base)."""
        return int(self.tk[0])

    @property
    def biases(self) -> dict:
        """Current estimates: gyro bias [rad/s], accel bias [m/s^2], scale factors [-] (base_link)."""
        x = self.x
        return {"gyro_bias": x[10:13].copy(), "accel_bias": x[13:16].copy(),
                "gyro_scale": x[16:19].copy(), "accel_scale": x[19:22].copy()}

    # ------------------------------------------------------------------ counters
    def _count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def statistics(self) -> dict:
        """Counters and mean normalized innovation squared (NIS) per measurement kind."""
        out = dict(sorted(self.counters.items()))
        for k, v in self.nis.items():
            if v[0]:
                out[f"{k}_nis_mean"] = v[1] / v[0]
                out[f"{k}_dof"] = v[2]
        return out

    # ------------------------------------------------------------------ IMU input
    def add_imu(self, t_ns: int, gyro_rad_s, accel_m_s2) -> bool:
        """A mean angular rate [rad/s] and specific force [m/s^2] (base_link FLU, mounting already
        applied by the bridge) over the interval ending at t_ns (the contract's /imu/data_raw;
        ``imu.latency_s`` is subtracted from the stamp). Returns whether the sample was used."""
        g = np.asarray(gyro_rad_s, float)
        a = np.asarray(accel_m_s2, float)
        return self._add_imu(int(t_ns) - self.p.imu_latency_ns, g, a, rates=True)

    def add_imu_increments(self, t_ns: int, dtheta_rad, dvel_m_s) -> bool:
        """Angle [rad] and velocity [m/s] increments (base_link FLU) over the interval ending at t_ns."""
        return self._add_imu(int(t_ns) - self.p.imu_latency_ns, np.asarray(dtheta_rad, float),
                             np.asarray(dvel_m_s, float), rates=False)

    def add_imu_batch(self, t_ns, gyro, accel, increments: bool = False) -> int:
        """Many IMU samples at once; equivalent to calling add_imu (or add_imu_increments) for each in
        order with nothing else in between. Returns the number used."""
        t_ns = np.asarray(t_ns, np.int64) - self.p.imu_latency_ns
        gyro = np.asarray(gyro, float)
        accel = np.asarray(accel, float)
        n = len(t_ns)
        if n == 0:
            return 0
        if not self._push_bulk(t_ns, gyro, accel, not increments):
            used = 0
            for i in range(n):
                used += self._push_imu(int(t_ns[i]), gyro[i], accel[i], not increments)
        else:
            used = n
        self._after_imu()
        return used

    def _push_bulk(self, t: np.ndarray, g: np.ndarray, a: np.ndarray, rates: bool) -> bool:
        """Vectorized _push_imu for a clean batch (finite, in range, increasing, no gap); False
        (nothing done) when the batch needs the per-sample path. Same arithmetic as _push_imu."""
        last = self._t_imu_last
        if last is None or self._dt_nom is None or g.shape != (len(t), 3) or a.shape != (len(t), 3):
            return False
        dt = np.diff(np.r_[np.int64(last), t])
        if dt.min() <= 0 or dt.max() > self.p.max_gap_ns or not (np.isfinite(g).all() and np.isfinite(a).all()):
            return False
        if rates:
            gr, ar = g, a
        else:
            span = np.r_[np.int64(self._dt_nom), dt[:-1]] * 1e-9
            gr, ar = g / span[:, None], a / span[:, None]
        if np.abs(gr).max() > self.p.max_rate or np.abs(ar).max() > self.p.max_accel:
            return False
        n = len(t)
        buf = self._imu
        buf.reserve(n)
        i = buf.n
        buf.arr["t"][i:i + n] = t
        buf.arr["dt"][i:i + n] = dt
        if rates:
            buf.arr["dth"][i:i + n] = g * (dt * 1e-9)[:, None]
            buf.arr["dv"][i:i + n] = a * (dt * 1e-9)[:, None]
        else:
            buf.arr["dth"][i:i + n] = g
            buf.arr["dv"][i:i + n] = a
        buf.n += n
        self._dt_nom = int(dt[-1])
        self._last_rate = (gr[-1].copy(), ar[-1].copy())
        self._t_imu_last = int(t[-1])
        self.last_input_ns["imu"] = self._t_imu_last
        self._count("imu_used", n)
        return True

    def _add_imu(self, t: int, g: np.ndarray, a: np.ndarray, rates: bool) -> bool:
        ok = self._push_imu(t, g, a, rates)
        if ok:
            self._after_imu()
        return ok

    def _push_imu(self, t: int, g: np.ndarray, a: np.ndarray, rates: bool) -> bool:
        last = self._t_imu_last
        if rates and last is not None and self._dt_nom is not None and 0 < t - last <= self.p.max_gap_ns \
                and g.shape == (3,) and a.shape == (3,):
            # the common case in one pass (the same arithmetic as below); comparisons with NaN are false
            mr, ma = self.p.max_rate, self.p.max_accel
            g0, g1, g2 = g.tolist()
            a0, a1, a2 = a.tolist()
            if -mr <= g0 <= mr and -mr <= g1 <= mr and -mr <= g2 <= mr and \
                    -ma <= a0 <= ma and -ma <= a1 <= ma and -ma <= a2 <= ma:
                dt = t - last
                self._dt_nom = dt
                self._write_imu(t, dt, g * (dt * 1e-9), a * (dt * 1e-9))
                self._imu_used(t, g, a)
                return True
        if g.shape != (3,) or a.shape != (3,) or not (np.isfinite(g).all() and np.isfinite(a).all()):
            self._count("imu_rejected_nan")
            return False
        if last is not None and t <= last:
            self._count("imu_rejected_duplicate" if t == last else "imu_rejected_backwards")
            return False
        if last is None:
            self._t_imu_last = t
            self._t_imu_first = t
            self._count("imu_first")
            if rates:
                self._last_rate = (g.copy(), a.copy())
            return True
        dt = t - last
        if rates:
            gr, ar = g, a
        else:
            span = (self._dt_nom or dt) * 1e-9
            gr, ar = g / span, a / span
        if np.abs(gr).max() > self.p.max_rate or np.abs(ar).max() > self.p.max_accel:
            self._count("imu_rejected_range")
            return False
        if dt > self.p.max_gap_ns and self._dt_nom is not None:
            # bridge the gap with the last rates held, then this sample over its nominal interval
            self._count("imu_gaps")
            gdt = dt - self._dt_nom
            lg, la = self._last_rate
            self._write_imu(last + gdt, gdt, lg * gdt * 1e-9, la * gdt * 1e-9)
            dt = self._dt_nom
        elif self._dt_nom is None or dt <= self.p.max_gap_ns:
            self._dt_nom = dt
        if rates:
            self._write_imu(t, dt, g * (dt * 1e-9), a * (dt * 1e-9))
        else:
            self._write_imu(t, dt, g, a)
        self._imu_used(t, gr, ar)
        return True

    def _write_imu(self, t: int, dt: int, dth: np.ndarray, dv: np.ndarray) -> None:
        """Append one IMU buffer row: end stamp, span [ns] and the increments over it."""
        buf = self._imu
        buf.reserve(1)
        i = buf.n
        arr = buf.arr
        arr["t"][i] = t
        arr["dt"][i] = dt
        arr["dth"][i] = dth
        arr["dv"][i] = dv
        buf.n += 1

    def _imu_used(self, t: int, gr: np.ndarray, ar: np.ndarray) -> None:
        """Bookkeeping of an accepted sample ending at t with mean rates gr [rad/s], ar [m/s^2]."""
        self._last_rate = (gr.copy(), ar.copy())
        self._t_imu_last = t
        self.last_input_ns["imu"] = t
        self._count("imu_used")

    def _after_imu(self) -> None:
        if self.p.zupt_enabled:
            self._zupt_detect()
        if not self.initialized:
            self._try_init()
            if not self.initialized:
                self._trim_preinit()
                return
        if not self.output_due(self._t_imu_last + self.p.imu_latency_ns):
            return   # no grid output due yet: integrate with the next (the result does not depend on the split)
        self._process()
        self._emit()
        self._trim()

    # ------------------------------------------------------------------ stationarity
    def _window(self, t_end: int, span: int):
        buf = self._imu
        t = buf.arr["t"][:buf.n]
        i0 = int(np.searchsorted(t, t_end - span, side="right"))
        i1 = int(np.searchsorted(t, t_end, side="right"))
        return i0, i1

    def _stationary(self, t_end: int, span: int) -> bool:
        i0, i1 = self._window(t_end, span)
        buf = self._imu
        if i1 - i0 < 5 or buf.arr["t"][i0] - buf.arr["dt"][i0] > t_end - span + span // 4 + 1:
            return False
        dt = buf.arr["dt"][i0:i1] * 1e-9
        wr = buf.arr["dth"][i0:i1] / dt[:, None]
        fr = buf.arr["dv"][i0:i1] / dt[:, None]
        if np.sqrt((wr**2).sum(1)).max() > self.p.zupt_gyro_max:
            return False
        return float(np.std(np.sqrt((fr**2).sum(1)))) <= self.p.zupt_accel_std_max

    def _zupt_detect(self) -> None:
        t_last = self._t_imu_last
        if self._zupt_next_check is None:
            self._zupt_next_check = (t_last // self.p.zupt_period_ns + 1) * self.p.zupt_period_ns
        while self._zupt_next_check <= t_last:
            tc = self._zupt_next_check
            self._zupt_next_check += self.p.zupt_period_ns
            if self.initialized and self._stationary(tc, self.p.zupt_window_ns):
                self._count("zupt_detected")
                self._insert("zupt", tc, None)
                if self.p.zaru_enabled and tc - self._last_zaru >= self.p.zupt_window_ns:
                    # zero angular rate over the (non-overlapping) still window: the gyro biases
                    i0, i1 = self._window(tc, self.p.zupt_window_ns)
                    buf = self._imu
                    T = float(buf.arr["dt"][i0:i1].sum()) * 1e-9
                    wm = buf.arr["dth"][i0:i1].sum(0) / T
                    self._last_zaru = tc
                    self._insert("zaru", tc, (wm, T))

    # ------------------------------------------------------------------ measurement input
    def add_gnss(self, t_ns: int, lat_deg: float, lon_deg: float, h_m: float, cov_enu_m2=None) -> bool:
        """An RTK position of the primary antenna at its own epoch t_ns; cov_enu_m2 (3x3 or None)."""
        t = int(t_ns)
        vals = np.array([lat_deg, lon_deg, h_m], float)
        if not np.isfinite(vals).all() or abs(vals[0]) > 90 or abs(vals[1]) > 360:
            self._count("gnss_rejected_nan")
            return False
        cov = self._cov3(cov_enu_m2, self.p.rtk_sigma_h, self.p.rtk_sigma_v, self.p.rtk_sigma_min,
                         self.p.rtk_sigma_max, "gnss")
        if cov is None:
            return False
        if not self._epoch_ok("gnss", t):
            return False
        self._fixes = (self._fixes + [(t, math.radians(vals[0]), math.radians(vals[1]), vals[2], cov)])[-20:]
        if not self.initialized:
            self._try_init()
            return self.initialized
        return self._insert("gnss", t, (math.radians(vals[0]), math.radians(vals[1]), vals[2], cov))

    def add_baseline(self, t_ns: int, vec_enu_m, cov_enu_m2=None) -> bool:
        """The GNSS-compass vector primary -> secondary antenna in ENU [m] at epoch t_ns."""
        if not self.p.baseline_enabled:
            return False
        t = int(t_ns)
        b = np.asarray(vec_enu_m, float)
        if b.shape != (3,) or not np.isfinite(b).all():
            self._count("baseline_rejected_nan")
            return False
        s = self.p.baseline_sigma
        cov = self._cov3(cov_enu_m2, s, s, self.p.baseline_sigma_min, 1.0, "baseline")
        if cov is None:
            return False
        if abs(np.linalg.norm(b) - np.linalg.norm(self.p.baseline_body)) > self.p.baseline_length_tol:
            self._count("baseline_rejected_length")
            return False
        if not self._epoch_ok("baseline", t):
            return False
        self._baselines = (self._baselines + [(t, b, cov)])[-20:]
        if not self.initialized:
            self._try_init()
            return self.initialized
        return self._insert("baseline", t, (b, cov))

    def add_mag(self, t_ns: int, field_t) -> bool:
        """A magnetometer sample [T] in base_link (hard iron from config is removed here)."""
        if not self.p.mag_enabled:
            return False
        t = int(t_ns)
        m = np.asarray(field_t, float)
        if m.shape != (3,) or not np.isfinite(m).all():
            self._count("mag_rejected_nan")
            return False
        if not self._epoch_ok("mag", t):
            return False
        m = m - self.p.hard_iron
        self._mags = (self._mags + [(t, m)])[-20:]
        if not self.initialized:
            self._try_init()
            return self.initialized
        if self._last_mag_used is not None and t - self._last_mag_used < self.p.mag_period_ns:
            self._count("mag_skipped_rate")
            return False
        self._last_mag_used = t
        return self._insert("mag", t, m)

    def _epoch_ok(self, kind: str, t: int) -> bool:
        last = self._last_epoch.get(kind)
        if last is not None and t <= last:
            self._count(f"{kind}_rejected_{'duplicate' if t == last else 'backwards'}")
            return False
        self._last_epoch[kind] = t
        self.last_input_ns[kind] = t
        return True

    def _cov3(self, cov, sh, sv, smin, smax, kind):
        if cov is None:
            return np.diag([sh**2, sh**2, sv**2])
        c = np.asarray(cov, float)
        if c.shape == (9,):
            c = c.reshape(3, 3)
        if c.shape == (3,):
            c = np.diag(c)
        if c.shape != (3, 3) or not np.isfinite(c).all():
            self._count(f"{kind}_rejected_cov")
            return None
        c = 0.5 * (c + c.T)
        if np.all(c == 0):
            return np.diag([sh**2, sh**2, sv**2])
        ev = np.linalg.eigvalsh(c)
        if ev.min() < -1e-12 * max(ev.max(), 1e-30) or ev.max() > smax**2 or np.diag(c).min() <= 0:
            self._count(f"{kind}_rejected_cov")
            return None
        d = np.diag(c)
        floor = np.maximum(d, smin**2) - d
        return c + np.diag(floor)

    def _insert(self, kind: str, t: int, payload) -> bool:
        """Queue a measurement at its epoch; roll back and re-process when it is late."""
        if self._nodes.n == 0 or t <= int(self._nodes.arr["t"][0]):
            self._count(f"{kind}_rejected_too_old")
            return False
        self._seq += 1
        bisect.insort(self._meas, (t, self._order(kind), self._seq, kind, payload))
        if t <= self.tk[0]:
            # late: re-process from the checkpoint before t at the next processing (several late
            # arrivals between two IMU samples share one rollback; the result is the same)
            self._count(f"{kind}_late")
            self._dirty = t if self._dirty is None else min(self._dirty, t)
        return True

    @staticmethod
    def _order(kind: str) -> int:
        return {"gnss": 0, "baseline": 1, "mag": 2, "zupt": 3, "zaru": 4}.get(kind, 9)

    # ------------------------------------------------------------------ initialization
    def initialize(self, t_ns: int, lat_deg: float, lon_deg: float, h_m: float, vel_enu, att_bn: Rotation,
                   sigma_pos_m=(0.01, 0.01, 0.02), sigma_vel_m_s=(0.02, 0.02, 0.02),
                   sigma_att_rad=(0.01, 0.01, 0.02), gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0),
                   P0: np.ndarray | None = None) -> None:
        """Start the filter at t_ns from a known state (base_link position, ENU velocity, R_b^n).
        sigma_att_rad is about the n-frame E, N, U axes. IMU samples before t_ns are not used."""
        if self.initialized:
            raise FusionError("the fusion filter is already initialized")
        x = make_state(math.radians(lat_deg), math.radians(lon_deg), h_m, vel_enu, att_bn, gyro_bias, accel_bias)
        if P0 is None:
            d = np.r_[np.square(sigma_pos_m), np.square(sigma_vel_m_s), np.square(sigma_att_rad),
                      [self.p.gyro_bias_init**2] * 3, [self.p.accel_bias_init**2] * 3,
                      [self.p.gyro_scale_sigma**2 if self.p.scale_factors else 0.0] * 3,
                      [self.p.accel_scale_sigma**2 if self.p.scale_factors else 0.0] * 3]
            P0 = np.diag(d)
        self._start(int(t_ns), x, np.array(P0, float))

    def _start(self, t0: int, x: np.ndarray, P0: np.ndarray) -> None:
        self.x = x.copy()
        self.P = 0.5 * (P0 + P0.T)
        self.w = np.zeros(NW)
        self.phi = np.eye(NE)
        buf = self._imu
        t = buf.arr["t"][:buf.n]
        k = int(np.searchsorted(t, t0, side="right"))  # first sample ending after t0
        self.tk[:] = (t0, k)
        self.initialized = True
        self._count("initialized")
        self._emitted_to = (t0 // self.grid) * self.grid if t0 % self.grid else t0 - self.grid
        n = self._nodes
        n.reserve(1)
        i = n.n
        n.arr["t"][i] = t0
        n.arr["x"][i] = self.x
        n.arr["P"][i] = self.P
        n.arr["Pp"][i] = self.P
        n.arr["w"][i] = self.w
        n.arr["phi"][i] = self.phi
        n.arr["k"][i] = k
        n.arr["rts"][i] = True
        n.arr["dxu"][i] = 0.0
        n.arr["upd"][i] = False
        n.n += 1
        self.init_t_ns = t0
        if buf.n:
            self._process()
            self._emit()

    def _try_init(self) -> None:
        if self.initialized or not self._fixes or self._t_imu_last is None:
            return
        t_imu = self._t_imu_last
        tf, lat, lon, h, cov = self._fixes[-1]
        if tf > t_imu:
            return  # wait for IMU data up to the fix epoch
        p = self.p
        static = self._stationary(tf, p.init_static_ns)
        i0, i1 = self._window(tf, p.init_static_ns if static else min(p.init_static_ns, 1_000_000_000))
        if i1 - i0 < 5:
            return
        buf = self._imu
        have_span = t_imu - self._t_imu_first
        if not static and have_span < p.init_walking_ns:
            return
        fbar = buf.arr["dv"][i0:i1].sum(0) / (buf.arr["dt"][i0:i1].sum() * 1e-9)
        roll = math.atan2(fbar[1], fbar[2])
        pitch = math.atan2(-fbar[0], math.hypot(fbar[1], fbar[2]))
        tilt = Rotation.from_euler("xyz", [roll, pitch, 0.0])
        g = 9.80665
        s_tilt = math.hypot(p.accel_bias_init / g, 2e-4) if static else p.init_sigma_tilt_moving
        yaw, s_yaw = None, None
        bl = [b for b in self._baselines if abs(b[0] - tf) <= 1_000_000_000]
        if bl:
            tb, bn, bcov = bl[-1]
            u = tilt.apply(p.baseline_body)
            yaw = math.atan2(bn[1], bn[0]) - math.atan2(u[1], u[0])
            lh = math.hypot(bn[0], bn[1])
            s_yaw = math.hypot(math.sqrt(max(bcov[0, 0], bcov[1, 1])) / max(lh, 1e-3), s_tilt)
            self._count("init_yaw_baseline")
        else:
            mg = [m for m in self._mags if abs(m[0] - tf) <= 1_000_000_000]
            if mg and static:
                ml = tilt.apply(np.mean([m[1] for m in mg], axis=0))   # averaged over the static second
                if math.hypot(ml[0], ml[1]) >= p.mag_min_field:
                    yaw = math.pi / 2 - p.declination - math.atan2(ml[1], ml[0])
                    s_yaw = p.init_sigma_yaw_mag
                    self._count("init_yaw_mag")
        if yaw is None:
            return
        att = Rotation.from_euler("xyz", [roll, pitch, yaw])
        if static:
            v = np.zeros(3)
            s_v = p.init_sigma_vel_static
        else:
            older = [f for f in self._fixes[:-1] if 0.2e9 <= tf - f[0] <= 2.0e9]
            if not older:
                return
            f0 = older[-1]
            rm, rn = radii(lat)
            dtf = (tf - f0[0]) * 1e-9
            v = np.array([(lon - f0[2]) * (rn + h) * math.cos(lat), (lat - f0[1]) * (rm + h), h - f0[3]]) / dtf
            s_v = p.init_sigma_vel_moving
            self._count("init_moving")
        # start at the last IMU sample end at or before the fix epoch
        tvec = buf.arr["t"][:buf.n]
        j = int(np.searchsorted(tvec, tf, side="right")) - 1
        if j < 0:
            return
        t0 = int(tvec[j])
        la = att.apply(p.lever_arm)
        rm, rn = radii(lat)
        dt0 = (t0 - tf) * 1e-9
        dE, dN, dU = -la[0] + v[0] * dt0, -la[1] + v[1] * dt0, -la[2] + v[2] * dt0
        lat0 = lat + dN / (rm + h)
        lon0 = lon + dE / ((rn + h) * math.cos(lat))
        h0 = h + dU
        x = make_state(lat0, lon0, h0, v, att)
        P0 = np.zeros((NE, NE))
        P0[0:3, 0:3] = cov + np.eye(3) * (s_v * abs(dt0)) ** 2
        P0[3:6, 3:6] = np.eye(3) * s_v**2
        P0[6, 6] = P0[7, 7] = s_tilt**2
        P0[8, 8] = s_yaw**2
        P0[9:12, 9:12] = np.eye(3) * p.gyro_bias_init**2
        P0[12:15, 12:15] = np.eye(3) * p.accel_bias_init**2
        if p.scale_factors:
            P0[15:18, 15:18] = np.eye(3) * p.gyro_scale_sigma**2
            P0[18:21, 18:21] = np.eye(3) * p.accel_scale_sigma**2
        self._count("init_static" if static else "init_walking")
        self._last_epoch["gnss"] = tf
        self._start(t0, x, P0)

    def _trim_preinit(self) -> None:
        buf = self._imu
        if buf.n > 8192:
            keep = 4096
            self._imu_off += buf.n - keep
            buf.drop_head(buf.n - keep)

    # ------------------------------------------------------------------ processing
    def _rollback(self, t_m: int) -> None:
        nodes = self._nodes
        tarr = nodes.arr["t"][:nodes.n]
        i = int(np.searchsorted(tarr, t_m, side="left")) - 1  # latest node strictly before t_m
        i = max(i, 0)
        a = nodes.arr
        self.x = a["x"][i].copy()
        self.P = a["P"][i].copy()
        self.w = a["w"][i].copy()
        self.phi = np.eye(NE) if a["rts"][i] else a["phi"][i].copy()
        self.tk[:] = (a["t"][i], a["k"][i])
        nodes.n = i + 1
        self._count("reprocessed")

    def _pending(self) -> int:
        """Index in self._meas of the first measurement with epoch > current time."""
        return bisect.bisect_right(self._meas, (int(self.tk[0]), 99, _BIG))

    def _process(self) -> None:
        """Integrate the buffered IMU data, applying every queued measurement at its epoch."""
        buf = self._imu
        nodes = self._nodes
        if self._dirty is not None:
            self._rollback(self._dirty)
            self._dirty = None
        while True:
            ip = self._pending()
            t_stop = self._meas[ip][0] if ip < len(self._meas) else _BIG
            k_local = int(self.tk[1] - self._imu_off)
            if k_local >= buf.n and t_stop > self.tk[0]:
                return
            t_last = int(buf.arr["t"][buf.n - 1]) if buf.n else int(self.tk[0])
            span_end = min(t_stop, t_last)
            nmax = int(max(0, span_end - self.tk[0]) // self.grid) + 3
            nodes.reserve(nmax)
            a = nodes.arr
            tk = np.array([self.tk[0], k_local], np.int64)
            n1 = K.advance(self.x, self.P, self.w, self.phi, tk, buf.arr["t"], buf.arr["dt"], buf.arr["dth"],
                           buf.arr["dv"], buf.n, np.int64(t_stop), True, np.int64(self.grid), np.int64(self.rts_ns),
                           self.prm, a["t"], a["x"], a["P"], a["w"], a["phi"], a["k"], a["rts"], nodes.n,
                           nodes.n + nmax)
            if n1 > nodes.n:
                a["k"][nodes.n:n1] += self._imu_off
                a["Pp"][nodes.n:n1] = a["P"][nodes.n:n1]
                a["dxu"][nodes.n:n1] = 0.0
                a["upd"][nodes.n:n1] = False
            nodes.n = n1
            self.tk[:] = (tk[0], tk[1] + self._imu_off)
            if self.tk[0] != t_stop:
                return
            # at a measurement epoch: make sure a node exists here, then apply every measurement at t_stop
            self._node_here()
            j = ip
            while j < len(self._meas) and self._meas[j][0] == t_stop:
                self._cur_seq = self._meas[j][2]
                self._apply(self._meas[j][3], self._meas[j][4])
                j += 1
            i = nodes.n - 1
            nodes.arr["x"][i] = self.x
            nodes.arr["P"][i] = self.P

    def _node_here(self) -> None:
        nodes = self._nodes
        a = nodes.arr
        t = int(self.tk[0])
        if nodes.n and a["t"][nodes.n - 1] == t:
            i = nodes.n - 1
            if not a["rts"][i]:
                a["rts"][i] = True
                self.phi = np.eye(NE)
            return
        if self.w[6] > 0.0:
            K.cov_node(self.x, self.w, self.P, self.phi, self.prm)
        nodes.reserve(1)
        i = nodes.n
        a["t"][i] = t
        a["x"][i] = self.x
        a["P"][i] = self.P
        a["Pp"][i] = self.P
        a["w"][i] = self.w
        a["phi"][i] = self.phi
        a["k"][i] = self.tk[1]
        a["rts"][i] = True
        a["dxu"][i] = 0.0
        a["upd"][i] = False
        nodes.n += 1
        self.phi = np.eye(NE)

    # ------------------------------------------------------------------ updates
    def _update(self, kind: str, r: np.ndarray, H: np.ndarray, R: np.ndarray, gate: float) -> bool:
        """Gated update at the current node. Counters and NIS statistics count each measurement
        once (its first application; re-processing after a late arrival repeats it silently)."""
        first = self._cur_seq not in self._seen
        if first:
            self._seen.add(self._cur_seq)
        P0 = self.P.copy()
        dx = np.zeros(NE)
        d2 = K.kf_update(self.x, self.P, np.ascontiguousarray(r, dtype=float), np.ascontiguousarray(H),
                         np.ascontiguousarray(R, dtype=float), float(gate), dx)
        if d2 == -1.0:
            if first:
                self._count(f"{kind}_rejected_singular")
            return False
        if d2 < 0.0:
            if first:
                self._count(f"{kind}_rejected_gate")
            return False
        if first:
            st = self.nis.setdefault(kind, [0, 0.0, len(r)])
            st[0] += 1
            st[1] += d2
            self._count(f"{kind}_used")
        nodes = self._nodes
        i = nodes.n - 1
        if not nodes.arr["upd"][i]:
            nodes.arr["Pp"][i] = P0
            nodes.arr["upd"][i] = True
        nodes.arr["dxu"][i] += dx
        return True

    def _apply(self, kind: str, payload) -> None:
        x = self.x
        p = self.p
        if kind == "gnss":
            lat, lon, h, cov = payload
            r, H = M.gnss_position(x, lat, lon, h, p.lever_arm)
            self._update("gnss", r, H, cov, self._gate[3])
        elif kind == "baseline":
            b, cov = payload
            r, H = M.baseline_vector(x, b, p.baseline_body)
            self._update("baseline", r, H, cov, self._gate[3])
        elif kind == "mag":
            r, H, hz = M.mag_heading(x, payload, p.declination)
            if hz < p.mag_min_field:
                if self._cur_seq not in self._seen:
                    self._seen.add(self._cur_seq)
                    self._count("mag_rejected_weak")
                return
            self._update("mag", r, H, np.array([[p.mag_sigma**2]]), self._gate_mag)
        elif kind == "zupt":
            if float(np.linalg.norm(x[3:6])) > p.zupt_max_speed:
                if self._cur_seq not in self._seen:
                    self._seen.add(self._cur_seq)
                    self._count("zupt_skipped_moving")
                return
            r, H = M.zero_velocity(x)
            self._update("zupt", r, H, np.eye(3) * p.zupt_sigma**2, self._gate[3])
        elif kind == "zaru":
            if float(np.linalg.norm(x[3:6])) > p.zupt_max_speed:
                if self._cur_seq not in self._seen:
                    self._seen.add(self._cur_seq)
                    self._count("zaru_skipped_moving")
                return
            wm, T = payload
            r, H = M.zero_rate(x, wm)
            R = np.eye(3) * (p.gyro_arw**2 / T + p.zaru_sigma**2)
            self._update("zaru", r, H, R, self._gate[3])

    # ------------------------------------------------------------------ outputs
    def _emit(self) -> None:
        """Publish grid nodes up to now - lag that were not published yet."""
        if not self.initialized:
            return
        nodes = self._nodes
        a = nodes.arr
        t_ready = int(self.tk[0]) - self.p.output_lag_ns
        if t_ready <= self._emitted_to:
            return
        tarr = a["t"][:nodes.n]
        i0 = int(np.searchsorted(tarr, self._emitted_to, side="right"))
        i1 = int(np.searchsorted(tarr, t_ready, side="right"))
        idx = [i for i in range(i0, i1) if tarr[i] % self.grid == 0]
        if not idx:
            return
        if self.p.output_lag_ns > 0:
            xs, Ps = self._fixed_lag(np.array(idx))
        else:
            xs, Ps = a["x"][idx].copy(), a["P"][idx][:, :9, :9].copy()
        for j, i in enumerate(idx):
            rec = (int(tarr[i]), xs[j], Ps[j])
            self._outbox.append(rec)
            self._forward_t.append(rec[0])
            self._forward_x.append(rec[1])
            self._forward_P.append(rec[2])
        self._emitted_to = int(tarr[idx[-1]])

    def _fixed_lag(self, idx: np.ndarray):
        """Smoothed states at window grid nodes idx by an RTS pass over the window's smoother nodes."""
        from mls_fusion.smoother import rts_over

        a = self._nodes.arr
        n = self._nodes.n
        r = np.flatnonzero(a["rts"][:n])
        xs, Ps = rts_over(a["t"][r], a["x"][r], a["P"][r], a["Pp"][r], a["phi"][r], a["dxu"][r],
                          a["t"][idx], a["x"][idx], a["P"][idx])
        return xs, Ps

    def discard_outputs(self) -> int:
        """Drop the unpolled outputs (offline runs read forward_records instead). Returns how many."""
        n, self._outbox = len(self._outbox), []
        return n

    def poll_outputs(self) -> list[FusionOutput]:
        """The grid outputs published since the last poll, oldest first."""
        recs, self._outbox = self._outbox, []
        return [self._to_output(*r) for r in recs]

    def output_at(self, t_ns: int) -> FusionOutput | None:
        """The published output at grid time t_ns (None if not published yet or outside the memory)."""
        t = int(t_ns)
        i = bisect.bisect_left(self._forward_t, t)
        if i < len(self._forward_t) and self._forward_t[i] == t:
            return self._to_output(t, self._forward_x[i], self._forward_P[i])
        return None

    def _to_output(self, t: int, x: np.ndarray, P9: np.ndarray) -> FusionOutput:
        if self._orig_cache is None or self._orig_cache[0] is not self.origin:
            self._orig_cache = (self.origin,) + (origin_frame(self.origin) if self.origin is not None
                                                 else (np.zeros(3), np.eye(3)))
        _, e0, r0 = self._orig_cache
        row = np.empty(K.NOUT)
        K.output_row(x, P9, self._last_rate[0], e0, r0, self.origin is not None, row)
        return FusionOutput(t, row, self.origin is not None)

    def forward_records(self):
        """(t_ns (N,), x (N, 22), P9 (N, 9, 9)) of every output published so far."""
        if not self._forward_t:
            return np.zeros(0, np.int64), np.zeros((0, NX)), np.zeros((0, 9, 9))
        return np.array(self._forward_t, np.int64), np.array(self._forward_x), np.array(self._forward_P)

    # ------------------------------------------------------------------ memory
    def _trim(self, force: bool = False) -> None:
        nodes = self._nodes
        if nodes.n < 2 or (not force and nodes.n < 320):
            return
        a = nodes.arr
        cut = int(self.tk[0]) - self.p.history_ns - self.p.output_lag_ns - 2 * self.rts_ns
        j = int(np.searchsorted(a["t"][:nodes.n], cut, side="left"))
        # keep from the last smoother node before the cut (the fixed-lag pass starts there)
        r = np.flatnonzero(a["rts"][:j])
        j = int(r[-1]) if len(r) else 0
        if force:
            j = nodes.n
        if j < (1 if force else 256):
            return
        self._commit(0, j)
        nodes.drop_head(j)
        if nodes.n:
            kmin = int(a["k"][:nodes.n].min()) - 1
        else:
            kmin = int(self.tk[1]) - 1
        drop = kmin - self._imu_off - 8192
        if drop > 4096:
            self._imu.drop_head(drop)
            self._imu_off += drop
        t0 = int(a["t"][0]) if nodes.n else int(self.tk[0])
        m = bisect.bisect_left(self._meas, (t0 - 1, 0, 0))
        if m > 64:
            for e in self._meas[:m]:
                self._seen.discard(e[2])
            del self._meas[:m]
        if len(self._forward_t) > 20_000 and not self.keep_outputs:
            del self._forward_t[:10_000], self._forward_x[:10_000], self._forward_P[:10_000]

    def _commit(self, i0: int, i1: int) -> None:
        if not self.keep_history:
            return
        a = self._nodes.arr
        for i in range(i0, i1):
            t = int(a["t"][i])
            if t % self.grid == 0:
                self.final_grid_t.append(t)
                self.final_grid_x.append(a["x"][i].copy())
                self.final_grid_P.append(a["P"][i, :9, :9].copy())
            if a["rts"][i]:
                self.rts_t.append(t)
                self.rts_x.append(a["x"][i].copy())
                pf = a["P"][i].copy()
                self.rts_Pf.append(pf)
                self.rts_Pp.append(a["Pp"][i].copy() if a["upd"][i] else pf)
                self.rts_phi.append(a["phi"][i].copy())
                self.rts_dxu.append(a["dxu"][i].copy())

    def output_due(self, t_imu_ns: int) -> bool:
        """Whether an IMU sample stamped t_imu_ns (as given to add_imu) would make a grid output due
        (or the filter is not running yet, when every input may start it). Before that, the other
        inputs can wait: the filter applies them when it integrates, so holding them back until then
        changes no output (mls_fusion.live.InputBatcher)."""
        if not self.initialized:
            return True
        return int(t_imu_ns) - self.p.imu_latency_ns - self.p.output_lag_ns >= self._emitted_to + self.grid

    def mag_would_skip(self, t_ns: int) -> bool:
        """Whether add_mag(t_ns) would only be rate-limited (it then does not touch the IMU path)."""
        return (self.initialized and self._last_mag_used is not None
                and 0 < int(t_ns) - self._last_mag_used < self.p.mag_period_ns)

    def finish(self) -> None:
        """End of data (offline): commit every remaining node for the smoother."""
        if not self.initialized:
            return
        self._process()
        self._emit()
        self._trim(force=True)

