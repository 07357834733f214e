"""The fusion pipeline (DESIGN.md 4.4): a thin facade over the parts, samples in, poses out.

For every raw IMU sample ``k``:

1. checks (finite, time increases); before navigation, the start of navigation
   (:mod:`fusion.start`) gathers the stationary alignment;
2. the output predictor (:mod:`fusion.predictor`) integrates the raw sample;
3. the delayed horizon (:mod:`fusion.horizon`) passes the accelerometers through the denoiser
   (streaming MCRA, or a pass-through) and hands the filter (:mod:`fusion.navfilter`) every
   sample that has become final, with the aiding samples up to its time in time order;
4. the predictor is re-based on the filter after every correction, and the pose for ``k`` is
   published.

Aiding samples are only queued on arrival and consumed by filter steps, and filter steps depend
only on the IMU stream, so the result does not depend on how the threads interleave as long as
each sample arrives within the reorder window: the batch replay (:mod:`fusion.replay`) and the
streaming ``push_*`` calls give bit-identical output.

Bad input is counted in :class:`fusion.counters.Counters`: non-finite or backwards samples are
dropped, gaps are coasted through (the covariance grows), late aiding samples (older than the
filter) are dropped, invalid ones ignored, innovations beyond the χ² gate rejected.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import logging
import math

from fusion.counters import Counters
from fusion.earth import LocalFrame
from fusion.ekf import A0, EK, P0, ErrorStateEkf
from fusion.horizon import YAW_GYRO, DelayedHorizon, Denoiser, PassThrough
from fusion.mcra import Mcra
from fusion.measurements import Estimate, ImuSample, NavState, WheelSample, YawGyroSample
from fusion.navfilter import NavFilter
from fusion.pipeline_config import PipelineConfig
from fusion.pose import Pose
from fusion.predictor import OutputPredictor
from fusion.start import AlignmentResult, Initialiser
from fusion.strapdown import Strapdown

log = logging.getLogger(__name__)

_DEG = math.pi / 180.0

__all__ = ["Denoiser", "PassThrough", "Pipeline", "PipelineConfig", "make_denoiser"]


def make_denoiser(config: PipelineConfig) -> Denoiser:
    if not config.mcra:
        return PassThrough()
    return Mcra(config.mcra_params, channels=3, rate_hz=config.imu_rate_hz)


class Pipeline:
    """Streaming fusion: feed samples with ``push_*`` (or the scalar :meth:`imu`,
    :meth:`wheels`, :meth:`yaw_gyro`); ``push_imu`` returns the current pose."""

    def __init__(self, config: PipelineConfig, denoiser: Denoiser | None = None) -> None:
        self.config = config
        self.counters = Counters()
        self.state = NavState.INITIALIZING
        self.alignment: AlignmentResult | None = None
        self.horizon = DelayedHorizon(denoiser if denoiser is not None else make_denoiser(config),
                                      config.reorder_window_s, self.counters)
        self._horizon_s = self.horizon.delay / config.imu_rate_hz + config.reorder_window_s
        self.frame = LocalFrame(config.origin_latitude_deg * _DEG,
                                config.origin_longitude_deg * _DEG, config.origin_height_m)
        self.initialiser = Initialiser(config)
        self.predictor = OutputPredictor(
            self.frame, self.horizon.delay, config.reorder_window_s, config.imu_rate_hz,
            self._horizon_s, config.predictor_var_gain, config.std_every_s,
            config.filter.accel_bias)
        self.filter: NavFilter | None = None
        self._last_t = -math.inf
        self._k = -1  # raw index of the last accepted IMU sample
        self._since_rebase = 0

    # ------------------------------------------------------------------ public streaming API
    @property
    def delay_samples(self) -> int:
        return self.horizon.delay

    @property
    def imu_index(self) -> int:
        """Raw index of the newest accepted IMU sample (-1 before the first)."""
        return self._k

    @property
    def filter_index(self) -> int:
        """Raw index of the sample the delayed filter stands at (-1 before navigation)."""
        return self.filter.j if self.filter is not None else -1

    @property
    def nav(self) -> Strapdown | None:
        return self.filter.nav if self.filter is not None else None

    @property
    def ekf(self) -> ErrorStateEkf | None:
        return self.filter.ekf if self.filter is not None else None

    def push_imu(self, s: ImuSample) -> Estimate | None:
        """One raw IMU sample; returns the pose now (None while initializing/aligning)."""
        pose = self.imu(s.t, s.ax, s.ay, s.az, s.gx, s.gy, s.gz)
        return None if pose is None else pose.estimate(self.state)

    def push_yaw_gyro(self, s: YawGyroSample) -> None:
        self.yaw_gyro(s.t, s.rate_rad_s, s.valid)

    def push_wheels(self, s: WheelSample) -> None:
        self.wheels(s.t, s.left_rad_s, s.right_rad_s, s.valid)

    @property
    def last_estimate(self) -> Estimate | None:
        """The most recently published pose (None before navigation has started)."""
        p = self.predictor
        return p.pose.estimate(self.state) if p.published else None

    def status(self) -> dict[str, object]:
        """Filter health for the 1 Hz status message: state, counters, biases, lag."""
        return {
            "state": str(self.state),
            "mode": self.config.filter.mode,
            "mcra": self.config.mcra,
            "delay_s": self._horizon_s,
            "filter_lag_s": (self._last_t - self.filter.tj) if self.filter is not None else None,
            "counters": self.counters.as_dict(),
            "biases": self.biases(),
        }

    def biases(self) -> dict[str, float]:
        f = self.filter
        if f is None:
            return {"gyro_x": 0.0, "gyro_y": 0.0, "gyro_z": 0.0, "accel_x": 0.0, "accel_y": 0.0,
                    "accel_z": 0.0, "kvh": 0.0, "odometer_scale": 0.0}
        return {"gyro_x": f.bg[0], "gyro_y": f.bg[1], "gyro_z": f.bg[2],
                "accel_x": f.ba[0], "accel_y": f.ba[1], "accel_z": f.ba[2],
                "kvh": f.kvh.bias_rad_s, "odometer_scale": f.scale}

    def set_pose(self, heading_rad: float) -> None:
        """Heading from a ``set_pose`` message: the initial heading before navigation starts; a
        heading reset of the filter (and of the KVH reference) afterwards."""
        f = self.filter
        if f is None:
            self.initialiser.heading_rad = heading_rad
            return
        nav, ekf = f.nav, f.ekf
        d = math.remainder(heading_rad - nav.euler()[2], 2.0 * math.pi)
        nav.correct(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, d)
        # The vehicle moves along its body: its velocity turns with the heading.
        cd, sd = math.cos(d), math.sin(d)
        nav.vn, nav.ve = cd * nav.vn - sd * nav.ve, sd * nav.vn + cd * nav.ve
        f.kvh.yaw_rad += d
        # The new heading is known to the configured initial accuracy, uncorrelated.
        var = self.config.filter.init_heading_std ** 2
        extended = self.config.filter.extended
        for i in (A0 + 2, EK) if extended else (A0 + 2,):
            ekf.P[i, :] = 0.0
            ekf.P[:, i] = 0.0
            ekf.P[i, i] = var
        if extended:
            ekf.P[EK, A0 + 2] = ekf.P[A0 + 2, EK] = -var
        f.corrected = f.cov_changed = True
        self._rebase()

    def set_position(self, latitude_rad: float | None = None, longitude_rad: float | None = None,
                     height_m: float | None = None) -> None:
        """Position from a ``set_pose`` message (a part given as None stays as it is).

        Before navigation starts: where it starts (instead of the configured origin; NED
        stays about the origin). Afterwards: the pose now moves there — the delayed filter by
        the same offset, so the motion since its time is kept — and the position is known to
        the configured initial accuracy, uncorrelated.
        """
        f = self.filter
        if f is None:
            lat, lon, h = self.initialiser.position
            self.initialiser.position = (lat if latitude_rad is None else latitude_rad,
                                         lon if longitude_rad is None else longitude_rad,
                                         h if height_m is None else height_m)
            return
        nav, ekf = f.nav, f.ekf
        pub = self.predictor
        if pub.published:
            lat, lon, h = pub.pose.latitude_rad, pub.pose.longitude_rad, pub.pose.height_m
        else:
            lat, lon, h = nav.lat, nav.lon, nav.h
        nav.moved_to(nav.lat + (0.0 if latitude_rad is None else latitude_rad - lat),
                     nav.lon + (0.0 if longitude_rad is None else longitude_rad - lon),
                     nav.h + (0.0 if height_m is None else height_m - h))
        var = self.config.filter.init_position_std ** 2
        for i, given in enumerate((latitude_rad, longitude_rad, height_m)):  # north, east, down
            if given is not None:
                ekf.P[P0 + i, :] = 0.0
                ekf.P[:, P0 + i] = 0.0
                ekf.P[P0 + i, P0 + i] = var
        f.corrected = f.cov_changed = True
        self._rebase()

    # ------------------------------------------------------------------ samples
    def yaw_gyro(self, t: float, rate: float, valid: bool) -> None:
        """One KVH sample (rad/s about vehicle z)."""
        if not self.horizon.accept_yaw(t, rate, valid):
            return
        if self.filter is None:
            self.initialiser.yaw(t, rate)
            if t <= self.initialiser.align_end:
                return
        self.horizon.queue_yaw(t, rate)

    def wheels(self, t: float, left: float, right: float, valid: bool) -> None:
        """One rear-wheel sample (rad/s)."""
        if not self.horizon.accept_wheels(t, left, right, valid):
            return
        if self.filter is None and t <= self.initialiser.align_end:
            return
        self.horizon.queue_wheels(t, left, right)

    def imu(self, t: float, ax: float, ay: float, az: float, gx: float, gy: float, gz: float
            ) -> Pose | None:
        """One raw IMU sample; the pose now (None while initializing or aligning, or when
        the sample was dropped)."""
        c = self.counters
        c.imu += 1
        # One check for all: a NaN or infinity anywhere makes the sum non-finite (so does an
        # absurd 1e308, which is no sample either).
        if not math.isfinite(t + ax + ay + az + gx + gy + gz):
            c.imu_nonfinite += 1
            return None
        if t <= self._last_t:
            c.imu_backwards += 1
            return None
        dt = t - self._last_t
        if self._k >= 0 and dt > self.config.max_gap_s:
            c.imu_gaps += 1
        self._last_t = t
        self._k += 1
        k = self._k
        f = self.filter
        if f is None:
            init = self.initialiser
            if init.imu(t, ax, ay, az, gx, gy, gz):
                self.state = NavState.ALIGNING
            self.horizon.warm(ax, ay, az)
            if not init.ready(t):
                return None
            self._start(k, t)
            return self._publish(k, t)
        self.predictor.predict(k, t, dt, ax, ay, az, gx, gy, gz, f.bg, f.ba)
        h = self.horizon
        h.add_imu(k, t, ax, ay, az, gx, gy, gz, f.j)
        free = self.config.free
        rebase_every = self.config.rebase_every
        while h.ready(k, t):
            rk, rt, fx, fy, fz, rgx, rgy, rgz = h.pop()
            f.step(rk, rt, fx, fy, fz, rgx, rgy, rgz)
            h.filter_t = rt
            if not free:
                while h.has_aiding(rt):
                    kind, at, a, b = h.pop_aiding(rt)
                    if kind == YAW_GYRO:
                        f.yaw_sample(at, a)
                    else:
                        f.wheel_sample(at, a, b)
            self._since_rebase += 1
            if f.corrected or self._since_rebase >= rebase_every:
                self._rebase()
        return self._publish(k, t)

    # ------------------------------------------------------------------ internals
    def _start(self, k: int, t: float) -> None:
        s = self.initialiser.start(t)
        self.alignment = s.alignment
        self.filter = NavFilter(self.config, self.counters, s.nav, s.ekf, s.gyro_bias_rad_s,
                                s.kvh_bias_rad_s, s.alignment.yaw_rad, k, t)
        self.horizon.start(t)
        self.predictor.start(k, t)
        self._rebase()
        self.state = NavState.NAVIGATING

    def _rebase(self) -> None:
        assert self.filter is not None
        self._since_rebase = 0
        self.predictor.rebase(self.filter)

    def _publish(self, k: int, t: float) -> Pose | None:
        f = self.filter
        assert f is not None
        if not self.predictor.publish(k, t):
            self.counters.nonfinite_estimates += 1
            self.state = NavState.LOST
            return None
        self.counters.published += 1
        state = self.state
        if not self.config.free and state in (NavState.NAVIGATING, NavState.DEGRADED):
            # Degraded while no velocity aiding was fused for a while; navigating again once
            # one is (the filter's time is the one that counts).
            lapse = f.tj - f.last_aid_t > self.config.degraded_after_s
            self.state = NavState.DEGRADED if lapse else NavState.NAVIGATING
        return self.predictor.pose
