"""The filter step (DESIGN.md 4.3): strapdown on the delayed sample, covariance propagation,
the fusion of the aiding sources, and the recovery from faults.

:class:`NavFilter` owns the nominal state (the strapdown), the error-state covariance
(:class:`fusion.ekf.ErrorStateEkf`), the bias estimates and the aiding windows. Each
:meth:`step` advances the strapdown by one denoised IMU sample; wheel and KVH samples are added
to their windows as the horizon hands them out, and every update period (filter time) one
update tests and fuses each source on its own (:mod:`fusion.aid_wheels`,
:mod:`fusion.aid_heading`, :mod:`fusion.aid_zupt`), feeds the estimated errors back (the error
state is zero again) and lets :mod:`fusion.integrity`'s rules reset what stays rejected. An
IMU outage is bridged by dead reckoning (:meth:`bridge`).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from fusion import aid_zupt
from fusion.aid_heading import KvhHeading
from fusion.aid_wheels import WheelWindow, body_velocity, lever_m, nhc_measurement
from fusion.counters import Counters
from fusion.dead_reckoning import HOLE_S, DeadReckoning
from fusion.earth import A_M, earth_rate
from fusion.ekf import A0, BA0, BG0, BK, CHI2_GATE, EK, P0, SC, V0, ErrorStateEkf
from fusion.gyro_monitor import YawGyroMonitor
from fusion.horizon import YAW_GYRO
from fusion.integrity import SOURCES, AidSource
from fusion.odometry import axle_speed, imu_velocity
from fusion.pipeline_config import PipelineConfig
from fusion.rotation import euler_quat, quat_mul, quat_to_dcm, turned_offset
from fusion.start import fit_speed, level
from fusion.strapdown import Strapdown
from fusion.unseen_heading import UnseenHeading

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# What a yaw rate may do inside a hole in the KVH's samples: a random walk of this density
# (rad/s per √s; over a 1 s hole about 0.7° of heading, over 10 s about 20°).
_YAW_RATE_WALK = 0.02

# The paper mode's "follow" factor: process noise this many times the aid's variance per
# update period, so the 9-state filter does not average a correlated aiding error down.
_FOLLOW = 10.0


class NavFilter:
    """The delayed filter: state at raw IMU index ``j``, time ``tj``."""

    def __init__(self, config: PipelineConfig, counters: Counters, nav: Strapdown,
                 ekf: ErrorStateEkf, gyro_bias: list[float], accel_bias: list[float],
                 kvh_bias_rad_s: float, scale: float, kvh_heading_rad: float, k: int,
                 t: float) -> None:
        self.config = config
        self.counters = counters
        self.nav = nav
        self.ekf = ekf
        self.fp = config.filter
        self.extended = config.filter.extended
        # Bias estimates (rad/s, m/s²), odometer scale-factor error.
        self.bg = list(gyro_bias)
        self.ba = list(accel_bias)
        self.scale = scale
        self.kvh = KvhHeading()
        self.kvh.bias_rad_s = kvh_bias_rad_s
        self.kvh.time_std_s = config.yaw_time_std_s
        self.kvh.start(kvh_heading_rad, t, float(ekf.P[A0 + 2, A0 + 2]))
        self.wheels = WheelWindow()
        self.sources = {name: AidSource(name) for name in SOURCES}
        self.unseen = UnseenHeading()  # what outages did to the heading unknown to the KVH
        self.j = k
        self.tj = t
        self.t0 = t
        # Previous velocity and time (wheel samples interpolate between them); the corrected
        # gyro rates of the last two steps (the KVH is checked against them).
        self._pvn, self._pve, self._pvd = nav.vn, nav.ve, nav.vd
        self._pt = t
        self.wb = (0.0, 0.0, 0.0)
        self._wz_prev = 0.0
        self._gz_raw = self._gz_raw_prev = 0.0
        self._rates_seen = 0
        # The corrected z rates over the last three sigma of the KVH stamps' error (a ring):
        # a KVH sample may belong anywhere in that time.
        span = 3.0 * config.yaw_time_std_s * config.imu_rate_hz
        self._wz_ring = [0.0] * max(2, math.ceil(span) + 1)
        self._ring_i = 0
        self._kvh_good_t = t  # the last KVH sample that was plausible
        self.gyro_monitor = YawGyroMonitor(self.fp, config.yaw_time_std_s)
        self._monitor_reference(t)
        # Covariance propagation: specific-force sum and time since the last propagation.
        self._cov_n = 0
        self._cov_dt = 0.0
        # Sums in float attributes, not lists: compiled, a list's += boxes each float.
        self._cf_n = self._cf_e = self._cf_d = 0.0
        self._gs_x = self._gs_y = self._gs_z = self._gs_n = 0.0  # Σ corrected gyro, steps
        self._update_period = 1.0 / config.update_rate_hz
        self._next_update = t + self._update_period
        self.distance_m = 0.0  # driven since the start (the paper mode's position budget)
        self.last_aid_t = t  # last velocity aiding fused (wheels or standing still)
        self.last_wheel_t = -math.inf
        self._last_speed = 0.0
        self._speeds: deque[float] = deque(maxlen=9)  # the last wheel speeds (a median)
        # What rejected sources said meanwhile (for a source reset): (t, innovation, speed).
        self._rejected: dict[str, list[tuple[float, float, float]]] = {n: [] for n in SOURCES}
        self._reference_due = False
        # Set when the state was corrected (the predictor must re-base) and when the
        # covariance changed (the published sigmas must be refreshed).
        self.corrected = True
        self.cov_changed = True
        self.jumped = False  # a reset moved the state (the predictor forgets its history)
        # The error dynamics from the start, so the published sigmas grow over the horizon
        # before the first propagation (standing: the specific force is gravity's reaction).
        c = nav.dcm()
        wn, wd = earth_rate(math.sin(nav.lat), math.cos(nav.lat))
        ekf.model(0.0, 0.0, -nav.g, c, (wn, 0.0, wd), nav.nav_rate(),
                  2.0 * nav.g / (A_M + nav.h) if self.extended else 0.0)

    # ---- the strapdown on the delayed sample -----------------------------------------------
    def step(self, k: int, t: float, ax: float, ay: float, az: float, gx: float, gy: float,
             gz: float) -> None:
        nav = self.nav
        self.counters.filter_steps += 1
        dt = t - self.tj
        bg, ba = self.bg, self.ba
        wx, wy, wz = gx - bg[0], gy - bg[1], gz - bg[2]
        self._pvn, self._pve, self._pvd = nav.vn, nav.ve, nav.vd
        self._pt = self.tj
        nav.step(dt, wx * dt, wy * dt, wz * dt, (ax - ba[0]) * dt, (ay - ba[1]) * dt,
                 (az - ba[2]) * dt)
        self._wz_prev = self.wb[2]
        self._gz_raw_prev, self._gz_raw = self._gz_raw, gz
        self.wb = (wx, wy, wz)
        ring = self._wz_ring
        ring[self._ring_i] = wz
        self._ring_i = (self._ring_i + 1) % len(ring)
        self._rates_seen += 1
        self.j, self.tj = k, t
        self.distance_m += math.sqrt(nav.vn * nav.vn + nav.ve * nav.ve) * dt
        self._cf_n += nav.fn * dt
        self._cf_e += nav.fe * dt
        self._cf_d += nav.fd * dt
        self._cov_dt += dt
        self._cov_n += 1
        self._gs_x += wx
        self._gs_y += wy
        self._gs_z += wz
        self._gs_n += 1.0
        if self._cov_n >= self.config.cov_every:
            self.propagate()

    def update_due(self, t: float) -> bool:
        return t >= self._next_update

    def propagate(self) -> None:
        """P over the time since the last propagation, with its mean specific force."""
        nav = self.nav
        T = self._cov_dt
        if T <= 0.0:
            return
        wn, wd = earth_rate(math.sin(nav.lat), math.cos(nav.lat))
        gg = 2.0 * nav.g / (A_M + nav.h) if self.extended else 0.0
        self.ekf.propagate(T, self._cf_n / T, self._cf_e / T, self._cf_d / T, nav.dcm(),
                           (wn, 0.0, wd), nav.nav_rate(), gg,
                           None if self.extended else self._paper_budget())
        self._cf_n = self._cf_e = self._cf_d = 0.0
        self._cov_dt = 0.0
        self._cov_n = 0
        self.cov_changed = True

    def _paper_budget(self) -> FloatArray:
        """The paper mode's process noise for what its 9 states do not model (per second).

        Velocity and heading follow their aids (wheels, KVH) within one update, so their
        correlated errors — the odometer's scale, the KVH's drift since its anchor — are not
        averaged away. Position: nothing observes it, so the dead reckoning's errors from the
        scale, the heading and the tilt (the accelerometer bias seen as a tilt) grow with the
        distance driven d: a density of 2 σ² V d gives a variance σ² d², not σ² d. Tilt and
        velocity: the residual gyro and accelerometer biases act over the datasheet drift
        time."""
        fp = self.fp
        nav = self.nav
        speed = math.sqrt(nav.vn * nav.vn + nav.ve * nav.ve)
        period = self._update_period
        heading_var = self._heading_var()
        tilt_var = (fp.accel_bias / nav.g) ** 2
        along = fp.wheel_scale_std ** 2
        q = np.zeros(self.ekf.n)
        # The residual accelerometer bias, a slowly varying error: a random walk over its
        # datasheet correlation time.
        bias_q = fp.accel_bias ** 2 * fp.accel_drift_tau_s
        q[V0:V0 + 2] = _FOLLOW * (fp.wheel_scale_std * speed) ** 2 / period + bias_q
        q[V0 + 2] = bias_q
        q[P0:P0 + 2] = 2.0 * (along + heading_var) * speed * self.distance_m
        q[P0 + 2] = 2.0 * tilt_var * speed * self.distance_m
        q[A0:A0 + 2] = (0.1 * fp.gyro_bias) ** 2 * fp.gyro_drift_tau_s
        q[A0 + 2] = (_FOLLOW * self.kvh.drift_var(self.tj, fp) / period
                     if self.kvh.fresh(self.tj, self.config.yaw_stale_s)
                     else 2.0 * fp.gyro_bias ** 2 * (self.tj - self.kvh.t))
        return q

    def _heading_var(self) -> float:
        """Variance of the INS heading error (rad²)."""
        P = self.ekf.P
        return float(P[A0 + 2, A0 + 2])

    # ---- aiding samples ---------------------------------------------------------------------
    def yaw_sample(self, t: float, rate: float) -> None:
        kvh = self.kvh
        if kvh.seen and t - kvh.t > self.config.yaw_stale_s:
            # Back after a silence or a run of implausible samples: what it turned meanwhile
            # is unknown, so its integral starts again from the filter's heading.
            log.info("KVH usable again after %.2f s: its heading re-anchored to the filter's",
                     t - kvh.t)
            self._reanchor_kvh()
        if self._rates_seen >= 2:
            # The IMU's z rate over the KVH's interval: the two filter steps it spans.
            wz = self.wb[2]
            imu = 0.5 * (wz + self._wz_prev)
            ring = self._wz_ring
            if not kvh.plausible(rate, imu, max(ring) - min(ring), self.fp):
                self.counters.yaw_implausible += 1
                if t - self._kvh_good_t <= self.config.yaw_stale_s:
                    # The IMU's rate stands in for the interval, so the integral carries on
                    # (the next sample's rate over a hole would turn it by a wrong angle);
                    # for longer than the staleness limit the KVH is no reference at all.
                    kvh.add(t, imu + kvh.bias_rad_s, self.nav, self.wb[1], False)
                return
            self.gyro_monitor.add(t, rate, 0.5 * (self._gz_raw + self._gz_raw_prev))
        self._kvh_good_t = t
        kvh.add(t, rate, self.nav, self.wb[1])

    def _reanchor_kvh(self) -> None:
        """The KVH's integral from the filter's heading, so its error state is the heading
        error's negative (the innovation is INS minus KVH): the whole row of it, so that the
        covariance stays positive semi-definite (the cross term with the heading set alone,
        the others zeroed, made it indefinite)."""
        self.kvh.start(self.nav.euler()[2], self.tj, self._heading_var())
        if self.extended:
            P = self.ekf.P
            row = -P[A0 + 2, :]
            P[EK, :] = row
            P[:, EK] = row
            P[EK, EK] = P[A0 + 2, A0 + 2]
        self.cov_changed = True

    def wheel_sample(self, t: float, left: float, right: float) -> None:
        nav = self.nav
        cfg = self.config
        c = nav.dcm()
        v_body = body_velocity(left, right, cfg.vehicle, self.extended, self.scale, self.wb)
        speed = axle_speed(left, right, cfg.vehicle.wheel_radius_m)
        # INS velocity interpolated to the wheel time: encoder rates are tick counts over the
        # last wheel interval, so they belong to its middle.
        span = self.tj - self._pt
        te = t - cfg.wheel_time_offset_s
        a = min(max((te - self._pt) / span, -1.0), 1.0) if span > 0 else 1.0
        wx, wy, wz = self.wb
        self.wheels.add(self._pvn + (nav.vn - self._pvn) * a, self._pve + (nav.ve - self._pve) * a,
                        self._pvd + (nav.vd - self._pvd) * a, c, v_body, speed,
                        math.sqrt(wx * wx + wy * wy + wz * wz))
        self.last_wheel_t = t
        self._last_speed = speed * (1.0 + self.scale)
        self._speeds.append(self._last_speed)

    # ---- the update ---------------------------------------------------------------------------
    def update(self, t: float) -> None:
        """Test and fuse every source with data in this window, then the recovery rules."""
        self._next_update = t + self._update_period
        nav, ekf = self.nav, self.ekf
        cfg, fp = self.config, self.fp
        self.propagate()
        win = self.wheels
        c = nav.dcm()
        vn, ve, vd = nav.vn, nav.ve, nav.vd
        states = ekf.n
        stationary = (self.extended and win.n > 0 and win.speed_max < cfg.zupt_speed_mps
                      and win.rate_max < cfg.zupt_rate_rad_s)
        tests: list[tuple[str, FloatArray, FloatArray, FloatArray, int]] = []
        if stationary:
            cm = np.array(c).reshape(3, 3)
            z, h, r = aid_zupt.measurement(vn, ve, vd, cm, math.sin(nav.lat), math.cos(nav.lat),
                                           [self._gs_x, self._gs_y, self._gs_z, self._gs_n],
                                           self.kvh.rate_sum,
                                           self.kvh.samples, fp, states)
            tests.append(("zupt", z, h, r, 0))
            self.counters.zupts += 1
        else:
            if win.n:
                extra = 0.0 if self.extended else (fp.wheel_scale_std * self._last_speed) ** 2
                z, h, r = win.measurement(c, vn, ve, vd, fp, states, extra)
                tests.append(("wheels", z, h, r, 0))
            z, h, r = nhc_measurement(c, vn, ve, vd, self.wb, cfg.vehicle, fp, states,
                                      sideways=win.n == 0)
            tests.append(("nhc", z, h, r, 0))
        timing_var = self.kvh.take_timing_var()
        if timing_var > 0.0:  # the stamps' error in the integral since the last update
            if self.extended:
                ekf.inflate(EK, timing_var)
            else:
                self.kvh.anchor_var += timing_var
        if self.kvh.fresh(self.tj, cfg.yaw_stale_s):
            z, h, r = self.kvh.measurement(nav, self.tj, fp, states)
            tests.append(("heading", z, h, r, 0))
        accepted = False
        for name, z, h, r, _ in tests:
            gate = CHI2_GATE[len(z)] if fp.gate else 0.0
            fused = ekf.fuse(z, h, r, gate)
            src = self.sources[name]
            src.record(t, fused, self._update_period)
            self.counters.updates += 1
            if fused.accepted:
                accepted = True
                self._rejected[name].clear()
                if name in ("wheels", "zupt"):
                    self.last_aid_t = t
                if name == "zupt":  # standing, both yaw gyros' biases are observed
                    self._reference_due = True
            else:
                self.counters.updates_gated += 1
                speed = win.speed_sum / win.n if win.n else 0.0
                self._rejected[name].append((t, float(fused.innovation[0]), speed))
        self._reset_window()
        if accepted:
            self.feedback(ekf.take())
        else:
            ekf.take()
        if self._reference_due:
            self._monitor_reference(t)
        step = self.gyro_monitor.check(t)
        if step is not None:
            self._gyros_disagree(t, step)
        if tests:
            self._recover(t, [name for name, *_ in tests])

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
            bound = self.fp.scale_bound
            if abs(self.scale) > bound:  # a tyre is not that far off: hold it at the bound
                self.scale = math.copysign(bound, self.scale)
                self.counters.scale_bounded += 1
        self.corrected = self.cov_changed = True

    def _reset_window(self) -> None:
        self.wheels.reset()
        self._gs_x = self._gs_y = self._gs_z = self._gs_n = 0.0
        self.kvh.reset_window()

    # ---- recovery -----------------------------------------------------------------------------
    def _monitor_reference(self, t: float) -> None:
        P, fp = self.ekf.P, self.fp
        if self.extended:
            var = float(P[BG0 + 2, BG0 + 2] + P[BK, BK] - 2.0 * P[BG0 + 2, BK])
        else:  # the alignment's residual and the datasheet
            var = (0.1 * fp.gyro_bias) ** 2 + fp.kvh_bias ** 2
        self.gyro_monitor.reference(t, self.bg[2], self.kvh.bias_rad_s, var)
        self._reference_due = False

    def _gyros_disagree(self, t: float, step: float) -> None:
        """The KVH and the IMU's z gyro drifted apart by ``step`` (rad/s) within the monitor's
        window: one of them changed its bias. Which one, nothing here can tell: the heading
        and both biases are made that much less certain, and the paper mode's KVH heading
        drifts by as much from now on."""
        ekf, fp = self.ekf, self.fp
        w = self.gyro_monitor.window_s
        grown = (step * w) ** 2
        ekf.inflate(A0 + 2, grown)
        if self.extended:
            ekf.inflate(BG0 + 2, step * step)
            ekf.inflate(BK, step * step)
            ekf.inflate(EK, grown)
        else:
            self.kvh.extra_drift = max(self.kvh.extra_drift, abs(step))
            self.kvh.start(self.kvh.yaw_rad, self.tj, self.kvh.drift_var(self.tj, fp) + grown)
        self.sources["heading"].cleared()
        self.counters.resets += 1
        self.cov_changed = True
        self._monitor_reference(t)
        if not self.extended:  # no bias states to take the step: the monitor carries it
            self.gyro_monitor.shift_reference(step, step * step)
        log.warning("the yaw gyros disagree by %.1f deg/h: heading and gyro biases made less "
                    "certain", math.degrees(step) * 3600.0)

    def _recover(self, t: float, tested: list[str]) -> None:
        policy = self.config.resets
        srcs = self.sources
        if all(srcs[n].rejected_for(t) >= policy.full_reset_s for n in tested):
            self.full_reset(t, "every aiding source rejected")
            return
        for name in tested:
            s = srcs[name]
            if s.rejected_for(t) < policy.source_reset_s:
                continue
            if any(srcs[o].last_accept_t >= s.rejected_since for o in tested if o != name):
                self._source_reset(t, name)

    def _source_reset(self, t: float, name: str) -> None:
        """The source at fault is re-anchored to the filter (see :mod:`fusion.integrity`)."""
        ekf, fp = self.ekf, self.fp
        seen = self._rejected[name]
        if name == "heading" and seen:
            # The innovations' drift is the KVH's bias change: INS yaw - KVH yaw grows when the
            # KVH turns slower than the truck. A robust slope (a step in the innovations is
            # no drift), and no more than the bias disagreement the plausibility test allows
            # for: a larger KVH bias would make every later sample implausible.
            bound = 3.0 * (fp.kvh_bias + fp.gyro_bias)
            drift = min(max(_robust_slope(seen), -bound), bound)
            self.kvh.bias_rad_s -= drift
            self._reanchor_kvh()
            if self.extended:
                ekf.decouple(BK, drift * drift + fp.kvh_bias ** 2)
        elif name == "wheels" and seen:
            # The wheels are the only thing that measures the speed: after seconds of
            # disagreement the INS is the likelier one to be wrong (a slip or a skid lasts less).
            # Velocity from the wheels; the odometer scale uncertain by what they disagreed.
            ratio = float(np.mean([z / max(v, 0.5) for _, z, v in seen]))
            self._velocity_from_wheels(t)
            if self.extended:
                ekf.decouple(SC, min(ratio * ratio, fp.scale_bound ** 2)
                             + fp.wheel_scale_std ** 2)
        elif name == "nhc" and seen:
            z = np.array([v for _, v, _ in seen[-1:]])
            for i in range(3):
                ekf.inflate(V0 + i, float(z[0] ** 2))
        self.sources[name].cleared()
        seen.clear()
        self.counters.resets += 1
        self.corrected = self.cov_changed = self.jumped = True
        log.warning("%s rejected for %.1f s while the other aids agree: re-anchored to the filter",
                    name, self.config.resets.source_reset_s)

    def full_reset(self, t: float, why: str) -> None:
        """The INS is at fault: velocity from the wheels, heading from the KVH, covariance
        inflated by what the rejected sources said."""
        self._velocity_from_wheels(t)
        ekf = self.ekf
        if self.kvh.fresh(self.tj, self.config.yaw_stale_s):
            seen = self._rejected["heading"]
            miss = seen[-1][1] if seen else 0.0
            self._turn(-math.remainder(self.nav.euler()[2] - self.kvh.heading_at(self.tj),
                                       2.0 * math.pi))
            var = self._heading_var() + miss * miss
            ekf.decouple(A0 + 2, var)
            if self.extended:
                ekf.decouple(EK, var)
                ekf.P[EK, A0 + 2] = ekf.P[A0 + 2, EK] = -var
        # The position drifted with the velocity that was wrong while the sources were
        # rejected: as far as the worst rejected velocity innovation carried it.
        worst = max((abs(v) for n in ("wheels", "nhc", "zupt") for _, v, _ in
                     self._rejected[n]), default=0.0)
        lasted = max((self.sources[n].rejected_for(t) for n in SOURCES), default=0.0)
        for i in range(3):
            ekf.inflate(P0 + i, (worst * lasted) ** 2)
        for s in self.sources.values():
            if s.rejected_since != math.inf:
                s.cleared()
        for seen in self._rejected.values():
            seen.clear()
        self.counters.resets += 1
        self.counters.full_resets += 1
        self.corrected = self.cov_changed = self.jumped = True
        log.warning("filter reset: %s; velocity from the wheels, heading from the KVH", why)

    def _speed_after(self, wheels_after: list[tuple[float, float]]
                     ) -> tuple[float, float, float] | None:
        """The wheels' speed fit over the samples after an outage (:func:`fusion.start.fit_speed`:
        speed at the last, slope, slope sigma); None with fewer than three."""
        if len(wheels_after) < 3:
            return None
        r = self.config.vehicle.wheel_radius_m * (1.0 + self.scale)
        return fit_speed([t for t, _ in wheels_after], [w * r for _, w in wheels_after])

    def _level_after(self, imu_after: list[float], n_after: int,
                     wheels_after: list[tuple[float, float]],
                     fit: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        """Roll, pitch from the mean specific force less the wheels' acceleration (``fit``, of
        :meth:`_speed_after`) over the ``n_after`` samples after an outage (the in-motion
        levelling of :mod:`fusion.start`), and the tilt variance they leave; None when they
        span less than half the start window. Without MCRA's delay the lookahead holds 50 ms:
        a wheel speed slope over that, from tick-quantised speeds, was metres per second
        squared off (4.7° of roll, its sigma 0.05°)."""
        nav, fp = self.nav, self.fp
        half = 0.5 * self.config.moving_window_s
        if fit is None:
            return None
        span = wheels_after[-1][0] - wheels_after[0][0]
        if n_after < half * fp.imu_rate_hz or span < half:
            return None
        speed, accel, accel_std = fit
        # The slope's sigma is no smaller than the speeds' own noise allows over the span (a
        # fit through quantised speeds can leave no residual).
        accel_std = max(accel_std, fp.wheel_speed_std / (span * math.sqrt(len(wheels_after)
                                                                           / 12.0)))
        _, fx, fy, fz, gx, gy, gz = imu_after
        ba, bg = self.ba, self.bg
        roll, pitch = level(fx - ba[0], fy - ba[1], fz - ba[2], gx - bg[0], gy - bg[1],
                            gz - bg[2], speed, accel, lever_m(self.config.vehicle))
        return roll, pitch, (fp.accel_bias ** 2 + accel_std ** 2
                             + fp.accel_vibration ** 2 * fp.imu_rate_hz / n_after) / nav.g ** 2

    def _velocity_from_wheels(self, t: float, speed_mps: float | None = None,
                              speed_var: float = 0.0) -> None:
        """The INS velocity from the last wheel speed (when the wheels are fresh), or from
        ``speed_mps`` of variance ``speed_var`` (the wheels just after an outage), known to the
        wheels' noise and scale."""
        if speed_mps is None and t - self.last_wheel_t > self.config.yaw_stale_s:
            return
        nav, fp = self.nav, self.fp
        fx, fy, fz = lever_m(self.config.vehicle)
        wx, wy, wz = self.wb
        # The median of the last samples: one odd sample must not become the velocity.
        speed = (speed_mps if speed_mps is not None else
                 float(np.median(self._speeds)) if self._speeds else self._last_speed)
        body = imu_velocity(speed, wx, wy, wz, fx, fy, fz)
        c = nav.dcm()
        nav.vn = c[0] * body[0] + c[1] * body[1] + c[2] * body[2]
        nav.ve = c[3] * body[0] + c[4] * body[1] + c[5] * body[2]
        nav.vd = c[6] * body[0] + c[7] * body[1] + c[8] * body[2]
        cm = np.array(c).reshape(3, 3)
        rb = np.diag([fp.wheel_speed_std ** 2 + (fp.wheel_scale_std * speed) ** 2 + speed_var,
                      fp.nhc_lateral_std ** 2, fp.nhc_vertical_std ** 2])
        P = self.ekf.P
        P[V0:V0 + 3, :] = 0.0
        P[:, V0:V0 + 3] = 0.0
        P[V0:V0 + 3, V0:V0 + 3] = cm @ rb @ cm.T

    def _turn(self, d: float) -> None:
        """Turn the attitude by ``d`` about the vertical (a heading change), velocity with it."""
        nav = self.nav
        qz = euler_quat(0.0, 0.0, d)
        nav.qw, nav.qx, nav.qy, nav.qz = quat_mul(*qz, nav.qw, nav.qx, nav.qy, nav.qz)
        cd, sd = math.cos(d), math.sin(d)
        nav.vn, nav.ve = cd * nav.vn - sd * nav.ve, sd * nav.vn + cd * nav.ve

    # ---- an IMU outage ----------------------------------------------------------------------
    def bridge(self, t_end: float, events: list[tuple[int, float, float, float]],
               imu_after: list[float], n_after: int, wheels_after: list[tuple[float, float]]
               ) -> None:
        """Carry the state over an IMU outage from ``tj`` to ``t_end`` by dead reckoning with
        the aiding samples of the outage (``events``: the horizon's, in time order), level the
        attitude again from what follows it (``imu_after``: the mean raw IMU sample, t first,
        of ``n_after`` samples, and ``wheels_after``: the wheel samples, as the horizon's
        lookahead gives them), and grow the covariance by what that cannot know. Counted as a
        reset."""
        nav, ekf, fp = self.nav, self.ekf, self.fp
        gap = t_end - self.tj
        self.propagate()
        roll0, pitch, yaw = nav.euler()
        # Roll and pitch again, in motion, from what follows the outage (the road's grade and
        # bank changed under the truck meanwhile); the dead reckoning then takes the pitch
        # from the one before to the one after.
        fit_after = self._speed_after(wheels_after)
        levelled = self._level_after(imu_after, n_after, wheels_after, fit_after)
        dr = DeadReckoning(self.tj, yaw, pitch,
                           None if levelled is None else (t_end, levelled[1]))
        dr.seed(math.sqrt(nav.vn * nav.vn + nav.ve * nav.ve + nav.vd * nav.vd), self.wb[2])
        r = self.config.vehicle.wheel_radius_m
        kvh_seen = False
        speed = None
        # The KVH turns the truck about its own axis: the yaw rate it gives depends on the
        # roll and pitch, which go from the ones before the outage to the levelled ones after.
        roll1, pitch1 = (roll0, pitch) if levelled is None else (levelled[0], levelled[1])
        kvh_heading0 = self.kvh.heading_at(self.tj)
        for kind, t, a, b in events:
            if kind == YAW_GYRO:
                u = min(max((t - self.tj) / gap, 0.0), 1.0) if gap > 0.0 else 1.0
                self.kvh.add_steady(t, a, nav, roll0 + (roll1 - roll0) * u,
                                    pitch + (pitch1 - pitch) * u)
                self._kvh_good_t = t
                dr.yaw_rate(t, self.kvh.rate)
                kvh_seen = True
            else:
                speed = axle_speed(a, b, r) * (1.0 + self.scale)
                dr.speed(t, speed)
                self.last_wheel_t = t
                self._last_speed = speed
                self._speeds.append(speed)  # the velocity after the outage is these speeds
        # None inside the outage: the speed and yaw rate just after it, from the lookahead (the
        # wheels' fitted speed at its end, the IMU's mean z rate), so the dead reckoning
        # crosses the outage at the mean of both sides, as it crosses a hole. Without them, on
        # at the INS's last speed (yaw rate), the seed.
        speed_after: tuple[float, float] | None = None
        if speed is None and fit_after is not None:
            v_last, accel, accel_std = fit_after
            span = wheels_after[-1][0] - t_end
            speed_after = (v_last - accel * span, (accel_std * span) ** 2)
            dr.speed(t_end, speed_after[0])
        rate_after = not kvh_seen and len(imu_after) == 7
        if rate_after:
            dr.yaw_rate(t_end, imu_after[6] - self.bg[2])
        dr.until(t_end)
        c0 = quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz)
        # The KVH's own integral turns the truck over the outage when it saw all of it: the
        # dead reckoning, which splits its intervals at the wheel samples too, carries each
        # yaw rate half a KVH interval on (0.09° short at the end of a bend entry).
        turned = (self.kvh.heading_at(t_end) - kvh_heading0
                  if kvh_seen and dr.rate_holes.length_sum == 0.0 else dr.turned_rad)
        self._turn(turned)
        if levelled is not None:
            yaw_now = nav.euler()[2]
            nav.qw, nav.qx, nav.qy, nav.qz = euler_quat(levelled[0], levelled[1], yaw_now)
        # The dead reckoning carried the road contact under the rear axle; the IMU sits
        # ``lever`` from it, turned with the truck: in a 40° curve 1.2 m ahead moves it 0.8 m
        # more than the axle's path.
        dn, de, dd = turned_offset(c0, quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz),
                                   lever_m(self.config.vehicle))
        north, east, down = dr.north_m + dn, dr.east_m + de, dr.down_m + dd
        nav.moved_by(north, east, down)
        # What the dead reckoning cannot know grows the covariance.
        rate_known = kvh_seen or rate_after
        heading_var_before = self._heading_var()
        heading_var = heading_var_before + (fp.kvh_arw ** 2 * gap + (fp.kvh_bias * gap) ** 2
                                             if rate_known else (fp.max_accel * gap) ** 2)
        if kvh_seen:
            # The roll's path between its two ends is not known: ψ̇ = ω_z / cos φ is off by
            # ψ̇ tan φ δφ, over the turn (δφ: half the roll's change, and the tilt's sigma).
            d_roll = 0.5 * abs(roll1 - roll0) + math.sqrt(max(float(ekf.P[A0, A0]), 0.0))
            heading_var += (turned * math.tan(max(abs(roll0), abs(roll1))) * d_roll) ** 2
        # Holes in the aiding streams (a stalled host or link): what the speed may have done
        # inside them at the vehicle's acceleration bound, the yaw rate as a random walk.
        rh, sh = dr.rate_holes, dr.speed_holes
        hole_heading_var = (_YAW_RATE_WALK ** 2 * rh.length_sum / 3.0 + rh.jump_var
                            if rate_known else 0.0)
        speed_known = speed is not None or speed_after is not None
        hole_along_var = ((fp.max_accel / 4.0) ** 2 * sh.length_sum + sh.jump_var
                          if speed_known else 0.0)
        heading_var += hole_heading_var
        # The KVH's integral starts again after a hole or an outage it did not see: what the
        # crossing added to the heading is then seen by no aid (fusion.unseen_heading), kept
        # beside the filter and published, not put into the filter's heading.
        unseen = hole_heading_var > 0.0 or not kvh_seen
        filter_heading_var = heading_var_before if unseen else heading_var
        # Roll and pitch are not carried over the outage: the road's grade and bank change
        # under the truck meanwhile, at its last roll and pitch rates at least, and by what
        # an in-motion levelling could tell (the accelerometer bias and the vibration).
        # Without a levelling, what the last roll and pitch rates and an in-motion levelling
        # would allow; with one, its own accuracy, and the pitch's path in between uncertain
        # by half its change.
        wx, wy, _ = self.wb
        tilt_var = (levelled[2] if levelled is not None else
                    (math.hypot(wx, wy) * gap) ** 2 + (fp.road_tilt_rate * gap) ** 2
                    + (fp.accel_bias ** 2 + fp.accel_vibration ** 2 * fp.imu_rate_hz)
                    / nav.g ** 2)
        path_var = tilt_var + (0.0 if levelled is None else
                               (0.5 * (levelled[1] - pitch)) ** 2
                               + (0.5 * (levelled[0] - roll0)) ** 2)
        pos = dr.variance(fp.wheel_scale_std, math.sqrt(heading_var), math.sqrt(path_var))
        blind = (0.5 * fp.max_accel * gap * gap) ** 2 if not speed_known else hole_along_var
        # The outage breaks what tied position, velocity and attitude to each other and to
        # the biases: each is known afresh, the biases' own block kept.
        P = ekf.P
        nav_block = P[:A0 + 3, :A0 + 3].copy()
        P[:A0 + 3, :] = 0.0
        P[:, :A0 + 3] = 0.0
        P[P0:P0 + 3, P0:P0 + 3] = nav_block[P0:P0 + 3, P0:P0 + 3] + np.diag(
            [pos[0] + blind, pos[1] + blind, pos[2] + blind])
        P[V0:V0 + 3, V0:V0 + 3] = np.diag(np.diag(nav_block)[V0:V0 + 3])
        old_tilt = 0.0 if levelled is not None else 1.0
        P[A0, A0] = old_tilt * nav_block[A0, A0] + tilt_var
        P[A0 + 1, A0 + 1] = old_tilt * nav_block[A0 + 1, A0 + 1] + tilt_var
        P[A0 + 2, A0 + 2] = filter_heading_var
        if self.extended:
            # The heading came over the outage from the KVH, so its error is the KVH heading
            # state's (opposite sign) plus what the dead reckoning added on its own: written
            # as that combination, with every correlation of the KVH state's carried along,
            # the covariance stays positive semi-definite (a cross term set alone did not,
            # once the KVH state was correlated with its bias).
            ek = P[EK, :].copy()
            P[A0 + 2, :] = -ek
            P[:, A0 + 2] = -ek
            P[A0 + 2, A0 + 2] = max(filter_heading_var, float(ek[EK]))
            P.flat[:: ekf.n + 1] += ekf.Q * gap
        # The body rates now are the ones after the outage (the wheels' velocity of the IMU
        # turns with them: in a bend, ω_z · 1.2 m sideways; the rates from before a bend
        # entry left 0.36 m/s out, which the first updates put into the roll, 0.75° off).
        if len(imu_after) == 7:
            bg = self.bg
            self.wb = (imu_after[4] - bg[0], imu_after[5] - bg[1], imu_after[6] - bg[2])
        elif kvh_seen:
            self.wb = (0.0, 0.0, self.kvh.rate)
        # The velocity from the last wheel speeds; as far as the truck can accelerate since
        # the last of them (the whole outage without wheels, the end of a hole).
        if speed is not None:
            self._velocity_from_wheels(t_end)
        elif speed_after is not None:
            self._velocity_from_wheels(t_end, *speed_after)
        since = (t_end - self.last_wheel_t if speed is not None else
                 0.0 if speed_after is not None else gap)
        if since > HOLE_S:
            for i in range(3):
                ekf.inflate(V0 + i, (fp.max_accel * since) ** 2)
        self.distance_m += dr.distance_m
        self.tj = self._pt = t_end
        self._pvn, self._pve, self._pvd = nav.vn, nav.ve, nav.vd
        self._next_update = t_end + self._update_period
        self._reset_window()
        for s in self.sources.values():
            s.rejected_since = math.inf
        for seen in self._rejected.values():
            seen.clear()
        if unseen:
            # The KVH's integral crossed the hole (or the whole outage) its own way, from the
            # samples either side of it, unknown to its error state: it starts again from the
            # heading the dead reckoning carried across.
            self._reanchor_kvh()
            self.unseen.add(heading_var - heading_var_before, nav.lat, nav.lon, nav.h)
        self._monitor_reference(t_end)  # its window cannot span the outage
        self.counters.resets += 1
        self.counters.gaps_bridged += 1
        self.corrected = self.cov_changed = self.jumped = True
        aids = ", ".join(n for n, seen in (("wheels", speed is not None), ("KVH", kvh_seen))
                         if seen)
        if not aids:
            aids = ("no aids inside: crossed to the wheels and IMU after it"
                    if speed_after is not None and rate_after else "no aids: extrapolated")
        log.warning("IMU outage of %.2f s bridged by dead reckoning (%s)", gap, aids)


def _robust_slope(seen: list[tuple[float, float, float]]) -> float:
    """Theil-Sen slope of innovation against time: the median of the pairwise slopes, which a
    step or a few outliers do not move (fewer than two points: zero)."""
    if len(seen) < 2:
        return 0.0
    t = np.array([s[0] for s in seen])
    z = np.array([s[1] for s in seen])
    i, j = np.triu_indices(len(seen), 1)
    dt = t[j] - t[i]
    keep = dt > 0.0
    return float(np.median((z[j] - z[i])[keep] / dt[keep])) if keep.any() else 0.0
