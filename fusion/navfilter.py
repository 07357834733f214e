"""The filter step (DESIGN.md 4.3): strapdown on the delayed sample, covariance propagation,
and the fusion of the aiding samples up to its time.

:class:`NavFilter` owns the nominal state (the strapdown), the error-state covariance
(:class:`fusion.ekf.ErrorStateEkf`), the bias estimates and the aiding windows. Each
:meth:`step` advances the strapdown by one denoised IMU sample; wheel and KVH samples are
added to their windows as the horizon hands them out, and every ``update_every`` wheel
samples (or, with the wheels silent, every ``2 × update_every`` KVH samples) one update fuses
the window's observations (:mod:`fusion.aid_wheels`, :mod:`fusion.aid_heading`,
:mod:`fusion.aid_zupt`) and feeds the estimated errors back (the error state is reset to zero).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fusion import aid_zupt
from fusion.aid_heading import KvhHeading
from fusion.aid_wheels import WheelWindow, body_velocity
from fusion.counters import Counters
from fusion.earth import A_M, earth_rate
from fusion.ekf import BA0, BG0, BK, EK, SC, ErrorStateEkf
from fusion.pipeline_config import PipelineConfig
from fusion.strapdown import Strapdown

FloatArray = NDArray[np.float64]


class NavFilter:
    """The delayed filter: state at raw IMU index ``j``, time ``tj``."""

    def __init__(self, config: PipelineConfig, counters: Counters, nav: Strapdown,
                 ekf: ErrorStateEkf, gyro_bias: list[float], kvh_bias_rad_s: float,
                 kvh_heading_rad: float, k: int, t: float) -> None:
        self.config = config
        self.counters = counters
        self.nav = nav
        self.ekf = ekf
        self.extended = config.filter.extended
        # Bias estimates (rad/s, m/s²), odometer scale-factor error.
        self.bg = list(gyro_bias)
        self.ba = [0.0, 0.0, 0.0]
        self.scale = 0.0
        self.kvh = KvhHeading()
        self.kvh.bias_rad_s = kvh_bias_rad_s
        self.kvh.start(kvh_heading_rad, t)
        self.wheels = WheelWindow()
        self.j = k
        self.tj = t
        # Previous velocity and time (wheel samples interpolate between them); the corrected
        # gyro rates of the last step.
        self._pvn = self._pve = self._pvd = 0.0
        self._pt = t
        self.wb = (0.0, 0.0, 0.0)
        # Covariance propagation: specific-force sum and time since the last propagation.
        self._cov_n = 0
        self._cov_dt = 0.0
        self._cov_f = [0.0, 0.0, 0.0]
        self._gyro_sum = [0.0, 0.0, 0.0, 0.0]  # Σ corrected gyro (3), steps
        self.last_aid_t = t
        # Set when the state was corrected (the predictor must re-base) and when the
        # covariance changed (the published sigmas must be refreshed).
        self.corrected = True
        self.cov_changed = True

    # ---- the strapdown on the delayed sample -----------------------------------------------
    def step(self, k: int, t: float, ax: float, ay: float, az: float, gx: float, gy: float,
             gz: float) -> None:
        nav, ekf = self.nav, self.ekf
        self.counters.filter_steps += 1
        dt = t - self.tj
        bg, ba = self.bg, self.ba
        wx, wy, wz = gx - bg[0], gy - bg[1], gz - bg[2]
        self._pvn, self._pve, self._pvd = nav.vn, nav.ve, nav.vd
        self._pt = self.tj
        nav.step(dt, wx * dt, wy * dt, wz * dt, (ax - ba[0]) * dt, (ay - ba[1]) * dt,
                 (az - ba[2]) * dt)
        self.wb = (wx, wy, wz)
        self.j, self.tj = k, t
        cf = self._cov_f
        cf[0] += nav.fn * dt
        cf[1] += nav.fe * dt
        cf[2] += nav.fd * dt
        self._cov_dt += dt
        self._cov_n += 1
        gs = self._gyro_sum
        gs[0] += wx
        gs[1] += wy
        gs[2] += wz
        gs[3] += 1.0
        if dt > self.config.max_gap_s:
            self.propagate()
            ekf.inflate(dt)
        elif self._cov_n >= self.config.cov_every:
            self.propagate()

    def propagate(self) -> None:
        """P over the time since the last propagation, with its mean specific force."""
        nav = self.nav
        T = self._cov_dt
        if T <= 0.0:
            return
        cf = self._cov_f
        wn, wd = earth_rate(math.sin(nav.lat), math.cos(nav.lat))
        gg = 2.0 * nav.g / (A_M + nav.h) if self.extended else 0.0
        self.ekf.propagate(T, cf[0] / T, cf[1] / T, cf[2] / T, nav.dcm(), (wn, 0.0, wd),
                           nav.nav_rate(), gg)
        cf[0] = cf[1] = cf[2] = 0.0
        self._cov_dt = 0.0
        self._cov_n = 0
        self.cov_changed = True

    # ---- aiding samples ---------------------------------------------------------------------
    def yaw_sample(self, t: float, rate: float) -> None:
        self.kvh.add(t, rate, self.nav, self.wb[1])
        if self.wheels.n == 0 and self.kvh.samples >= 2 * self.config.update_every:
            self.update(t)  # no wheel samples (stopped or failed): heading alone

    def wheel_sample(self, t: float, left: float, right: float) -> None:
        nav = self.nav
        cfg = self.config
        c = nav.dcm()
        v_body = body_velocity(left, right, cfg.vehicle, self.extended, self.scale, self.wb)
        speed = 0.5 * cfg.vehicle.wheel_radius_m * (left + right)
        # INS velocity interpolated to the wheel time: encoder rates are tick counts over the
        # last wheel interval, so they belong to its middle.
        span = self.tj - self._pt
        te = t - cfg.wheel_time_offset_s
        a = min(max((te - self._pt) / span, -1.0), 1.0) if span > 0 else 1.0
        wx, wy, wz = self.wb
        self.wheels.add(self._pvn + (nav.vn - self._pvn) * a, self._pve + (nav.ve - self._pve) * a,
                        self._pvd + (nav.vd - self._pvd) * a, c, v_body, speed,
                        math.sqrt(wx * wx + wy * wy + wz * wz))
        if self.wheels.n >= cfg.update_every:
            self.update(t)

    # ---- the update ---------------------------------------------------------------------------
    def update(self, t: float) -> None:
        nav, ekf = self.nav, self.ekf
        cfg, fp = self.config, self.config.filter
        self.propagate()
        win = self.wheels
        n = win.n
        cm = np.array(nav.dcm()).reshape(3, 3)
        states = ekf.n
        stationary = (self.extended and n > 0 and win.speed_max < cfg.zupt_speed_mps
                      and win.rate_max < cfg.zupt_rate_rad_s)
        rows: list[np.ndarray] = []
        zs: list[float] = []
        rs: list[float] = []
        rblock: FloatArray | None = None
        if n:
            if stationary:
                zv, hv, rblock = aid_zupt.velocity(win.ins_n, win.ins_e, win.ins_d, n, fp,
                                                   states)
                self.counters.zupts += 1
            else:
                zv, hv, rblock = win.measurement(cm, fp, states)
            rows.append(hv)
            zs.extend(zv)
        # The KVH heading at the INS state's time tj, not at the aiding sample's time t: a wheel
        # frame between two IMU samples is fused at the next one, up to an IMU interval later
        # (in a turn that difference alone was enough to gate the update).
        use_yaw = self.kvh.fresh(self.tj, cfg.yaw_stale_s)
        if use_yaw:
            zy, hy, ry = self.kvh.measurement(nav, self.tj, fp, states)
            rows.append(hy)
            zs.append(zy)
            rs.append(ry)
        if stationary:
            zr, zz, zrs = aid_zupt.rates(cm, math.sin(nav.lat), math.cos(nav.lat),
                                         self._gyro_sum, self.kvh.rate_sum, self.kvh.samples,
                                         fp, states)
            rows.extend(zr)
            zs.extend(zz)
            rs.extend(zrs)
        self._reset_window()
        if not rows:
            return
        H = np.vstack(rows)
        m = H.shape[0]
        R = np.zeros((m, m))
        first = 3 if n else 0
        if rblock is not None:
            R[:3, :3] = rblock
        for i, rv in enumerate(rs):
            R[first + i, first + i] = rv
        z = np.array(zs)
        dx, _ = ekf.update(z, H, R, fp.gate_chi2)
        self.counters.updates += 1
        velocity_fused = dx is not None and n > 0
        if dx is None:
            self.counters.updates_gated += 1
            if not (n and use_yaw):
                return
            # A slipping wheel must not take the heading update down with it.
            dx, _ = ekf.update(z[3:4], H[3:4], R[3:4, 3:4], fp.gate_chi2)
            if dx is None:
                return
        if velocity_fused:  # heading alone leaves the velocity unaided: still degraded
            self.last_aid_t = t
        self.feedback(dx)

    def feedback(self, dx: FloatArray) -> None:
        """Remove the estimated errors from the nominal state (the error state is then zero)."""
        d = dx.tolist()
        self.nav.correct(d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8])
        if self.extended:
            bg, ba = self.bg, self.ba
            for i in range(3):
                bg[i] -= d[BG0 + i]
                ba[i] -= d[BA0 + i]
            self.kvh.bias_rad_s -= d[BK]
            self.kvh.yaw_rad -= d[EK]
            self.scale -= d[SC]
        self.corrected = self.cov_changed = True

    def _reset_window(self) -> None:
        self.wheels.reset()
        gs = self._gyro_sum
        gs[0] = gs[1] = gs[2] = gs[3] = 0.0
        self.kvh.reset_window()
