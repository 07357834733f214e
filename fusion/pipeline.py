"""The fusion pipeline (DESIGN.md 4.4): alignment, delayed-horizon filter, output predictor.

Data flow for every raw IMU sample ``k``:

1. checks (finite, time increases) and, until the alignment span has ended, stationary
   alignment; then
2. the *output predictor* integrates the raw sample (bias-corrected with the filter's current
   estimates) into running pre-integrals — rotation ``R_k`` from a fixed frame, velocity and
   position sums ``U_k``, ``W_k`` — kept in a ring buffer;
3. the accelerometers go through the denoiser (streaming MCRA, or a pass-through);
4. the *delayed filter* steps the strapdown on denoised sample ``j`` once the raw stream is
   ``delay`` samples and ``reorder_window_s`` seconds past it (so MCRA has made it final and
   every aiding sample up to ``t_j`` has arrived, whatever thread it came from), fusing the
   aiding samples with ``t <= t_j`` in time order;
5. the published pose for ``k`` is the filter state at ``j`` carried forward by the raw
   pre-integrals from ``j`` to ``k`` (``C_k = C_j R_jᵀ R_k``, ``v_k = v_j + C_j R_jᵀ (U_k - U_j)
   + (g - Coriolis) D``, and the same for position), i.e. the filter re-bases the predictor on
   every step without re-integrating anything (PX4 EKF2's output predictor, with the full gain).

Aiding samples are only queued on arrival and consumed by filter steps, and filter steps depend
only on the IMU stream, so the result does not depend on how the threads interleave as long as
each sample arrives within the reorder window: :func:`replay` (the batch path over a dataset)
and the streaming ``push_*`` API give bit-identical output.

Bad input is counted in :class:`Counters`: non-finite or backwards samples are dropped, gaps are
coasted through (the covariance grows), late aiding samples (older than the filter) are
dropped, invalid ones ignored, innovations beyond the χ² gate rejected.
"""

from __future__ import annotations

import logging
import math
from array import array
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from fusion import earth
from fusion.alignment import Aligner, AlignmentResult
from fusion.dataset import Dataset, DatasetMeta, FloatArray, VehicleGeometry
from fusion.ekf import A0, BA0, BG0, BK, EK, P0, SC, ErrorStateEkf, FilterParams
from fusion.mcra import Mcra, McraParams
from fusion.measurements import Estimate, ImuSample, NavState, WheelSample, YawGyroSample
from fusion.odometry import imu_velocity, planar_velocity
from fusion.strapdown import (
    LocalFrame,
    Strapdown,
    euler_quat,
    gravity,
    quat_euler,
    quat_to_dcm,
    radii,
)

log = logging.getLogger(__name__)

_DEG = math.pi / 180.0
_OMEGA = earth.OMEGA_IE_RAD_S

# Columns of a published-pose row (POSES_COLUMNS order, angles in degrees).
POSE_WIDTH = 19


class Denoiser(Protocol):
    """What the pipeline needs from MCRA: final samples in order and a latency bound."""

    @property
    def latency_samples(self) -> int: ...

    def push_sample(self, values: list[float]) -> FloatArray: ...


class PassThrough:
    """The denoiser with MCRA off: every sample is final at once."""

    latency_samples = 0

    def push_sample(self, values: list[float]) -> FloatArray:
        return np.asarray(values, dtype=np.float64).reshape(1, 3)


class _PreIntegral:
    """The output predictor at one raw sample: rotation R_k from the fixed pre-integration
    frame (quaternion), velocity and position sums U_k, W_k, and the sample time. Named float
    fields, not a tuple: compiled, they are stored unboxed, and the ring is reused."""

    qw: float
    qx: float
    qy: float
    qz: float
    u0: float
    u1: float
    u2: float
    w0: float
    w1: float
    w2: float
    t: float

    def __init__(self) -> None:  # what reset(0.0) does, here so mypyc sees every field set
        self.qw, self.qx, self.qy, self.qz = 1.0, 0.0, 0.0, 0.0
        self.u0 = self.u1 = self.u2 = self.w0 = self.w1 = self.w2 = self.t = 0.0

    def reset(self, t: float) -> None:
        """The identity (nothing integrated yet) at time ``t``."""
        self.qw, self.qx, self.qy, self.qz = 1.0, 0.0, 0.0, 0.0
        self.u0 = self.u1 = self.u2 = self.w0 = self.w1 = self.w2 = 0.0
        self.t = t

    def copy_from(self, o: _PreIntegral) -> None:
        self.qw, self.qx, self.qy, self.qz = o.qw, o.qx, o.qy, o.qz
        self.u0, self.u1, self.u2 = o.u0, o.u1, o.u2
        self.w0, self.w1, self.w2 = o.w0, o.w1, o.w2
        self.t = o.t


class _Published:
    """What the predictor published for raw sample ``k``: NED position, velocity, yaw."""

    k: int
    n: float
    e: float
    d: float
    vn: float
    ve: float
    vd: float
    yaw: float

    def __init__(self) -> None:
        self.k = -1
        self.n = self.e = self.d = self.vn = self.ve = self.vd = self.yaw = 0.0


class _Base:
    """The filter state at ``j`` as the predictor uses it (set by each re-base): C_j R_jᵀ as a
    quaternion and a DCM, velocity, gravity minus Coriolis, NED and geodetic position, the
    pre-integrals at j, the Coriolis rate, and the Earth rate seen in the pre-integration
    frame."""

    bw: float
    bx: float
    by: float
    bz: float
    m00: float
    m01: float
    m02: float
    m10: float
    m11: float
    m12: float
    m20: float
    m21: float
    m22: float
    vn: float
    ve: float
    vd: float
    gn: float
    ge: float
    gd: float
    pn: float
    pe: float
    pd: float
    pre: _PreIntegral
    lat: float
    lon: float
    h: float
    rmh: float
    rnh_cos: float
    an: float
    ae: float
    ad: float
    g: float
    yaw: float
    accel_bias_std: float
    ex: float
    ey: float
    ez: float

    def __init__(self) -> None:
        self.bw, self.bx, self.by, self.bz = 1.0, 0.0, 0.0, 0.0
        self.m00, self.m01, self.m02 = 1.0, 0.0, 0.0
        self.m10, self.m11, self.m12 = 0.0, 1.0, 0.0
        self.m20, self.m21, self.m22 = 0.0, 0.0, 1.0
        self.vn = self.ve = self.vd = self.gn = self.ge = self.gd = 0.0
        self.pn = self.pe = self.pd = 0.0
        self.pre = _PreIntegral()
        self.lat = self.lon = self.h = 0.0
        self.rmh = self.rnh_cos = 1.0
        self.an = self.ae = self.ad = self.g = self.yaw = self.accel_bias_std = 0.0
        self.ex = self.ey = self.ez = 0.0


@dataclass(slots=True)
class PipelineConfig:
    """Everything the pipeline needs; :meth:`from_meta` fills it from a dataset's meta.toml."""

    filter: FilterParams = field(default_factory=FilterParams)
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    origin_latitude_deg: float = 1.3483
    origin_longitude_deg: float = 103.6831
    origin_height_m: float = -20.0
    initial_heading_deg: float = 0.0
    # Stationary alignment span (s, sample time). None: ``alignment_duration_s`` from the
    # first IMU sample.
    alignment_start_s: float | None = None
    alignment_end_s: float | None = None
    alignment_duration_s: float = 30.0
    imu_rate_hz: float = 200.0
    mcra: bool = True
    mcra_params: McraParams = field(default_factory=McraParams)
    free: bool = False  # free-running INS after alignment (no aiding at all)
    reorder_window_s: float = 0.05
    # Covariance propagated every ``cov_every`` IMU samples; aiding fused every
    # ``update_every`` wheel samples (averaged), see DESIGN 4.4 and the module docstring.
    cov_every: int = 20
    update_every: int = 10
    # An IMU interval longer than this is a gap (counted, coasted through).
    max_gap_s: float = 0.05
    # The predictor is re-based on the filter every this many filter steps, and after every
    # update (re-basing later only means pre-integrating a little longer).
    rebase_every: int = 10
    # Gain of the running mean square of the predictor's difference from the filter (per
    # re-base, ~20-40 per second).
    predictor_var_gain: float = 0.01
    std_every_s: float = 0.1
    # A KVH sample older than this at update time does not aid the heading.
    yaw_stale_s: float = 0.2
    # No aiding fused for this long while navigating: state DEGRADED.
    degraded_after_s: float = 1.0
    # Stationary detection for ZUPT (extended mode): wheel speed and body rate below these.
    zupt_speed_mps: float = 0.01
    zupt_rate_rad_s: float = 0.02
    # Encoder speeds are averages over the last wheel interval: their time is this much earlier.
    wheel_time_offset_s: float = 0.005

    @classmethod
    def from_meta(cls, meta: DatasetMeta, mode: str = "paper", mcra: bool = True,
                  free: bool = False) -> PipelineConfig:
        return cls(
            filter=FilterParams.from_specs(meta.sensors, mode),
            vehicle=meta.vehicle,
            origin_latitude_deg=meta.origin.latitude_deg,
            origin_longitude_deg=meta.origin.longitude_deg,
            origin_height_m=meta.origin.height_m,
            initial_heading_deg=meta.initial_heading_deg,
            alignment_start_s=meta.alignment_start_s,
            alignment_end_s=meta.alignment_end_s if meta.alignment_end_s > 0 else None,
            imu_rate_hz=meta.sensors.imu_rate_hz,
            mcra=mcra,
            free=free,
        )


@dataclass(slots=True)
class Counters:
    """Per-sensor and filter counters for the status message."""

    imu: int = 0
    imu_nonfinite: int = 0
    imu_backwards: int = 0
    imu_gaps: int = 0
    yaw: int = 0
    yaw_invalid: int = 0
    yaw_late: int = 0
    yaw_backwards: int = 0
    wheels: int = 0
    wheels_invalid: int = 0
    wheels_late: int = 0
    wheels_backwards: int = 0
    filter_steps: int = 0
    updates: int = 0
    updates_gated: int = 0
    zupts: int = 0
    published: int = 0
    nonfinite_estimates: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def make_denoiser(config: PipelineConfig) -> Denoiser:
    if not config.mcra:
        return PassThrough()
    return Mcra(config.mcra_params, channels=3, rate_hz=config.imu_rate_hz)


class Pipeline:
    """Streaming fusion: feed samples with ``push_*``; ``push_imu`` returns the current pose."""

    def __init__(self, config: PipelineConfig, denoiser: Denoiser | None = None) -> None:
        self.config = config
        self.counters = Counters()
        self.state = NavState.INITIALIZING
        self.alignment: AlignmentResult | None = None
        self._denoiser = denoiser if denoiser is not None else make_denoiser(config)
        self._delay = int(self._denoiser.latency_samples)
        self._horizon_s = self._delay / config.imu_rate_hz + config.reorder_window_s
        self._aligner = Aligner()
        self._kvh_sum = 0.0
        self._kvh_n = 0
        self._frame = LocalFrame(config.origin_latitude_deg * _DEG,
                                 config.origin_longitude_deg * _DEG, config.origin_height_m)
        # Where navigation starts: the origin unless a set_pose says otherwise.
        self._start_position = (config.origin_latitude_deg * _DEG,
                                config.origin_longitude_deg * _DEG, config.origin_height_m)
        fp = config.filter
        self._extended = fp.extended
        self._last_t = -math.inf
        self._k = -1  # raw index of the last accepted IMU sample
        self._align_end = math.inf if config.alignment_end_s is None else config.alignment_end_s
        self._align_start = config.alignment_start_s
        # Raw samples waiting for the filter: (k, t, gx, gy, gz); denoised accelerations.
        self._raw: deque[tuple[int, float, float, float, float]] = deque()
        self._den: deque[tuple[float, float, float]] = deque()
        self._den_next = 0  # raw index of the next denoised sample to arrive
        self._wheel_q: deque[tuple[float, float, float]] = deque()
        self._yaw_q: deque[tuple[float, float]] = deque()
        self._wheel_last_t = -math.inf
        self._yaw_last_t = -math.inf
        self.nav: Strapdown | None = None
        self.ekf: ErrorStateEkf | None = None
        self._j = -1
        self._tj = 0.0
        # Bias estimates (rad/s, m/s²), KVH bias and heading, odometer scale.
        self._bg = [0.0, 0.0, 0.0]
        self._ba = [0.0, 0.0, 0.0]
        self._bk = 0.0
        self._scale = 0.0
        self._yaw_k = 0.0
        self._yaw_k_t = 0.0
        self._yaw_k_rate = 0.0
        self._yaw_seen = False
        # Filter-step bookkeeping: previous velocity (interpolation), last corrected gyro.
        self._pv = (0.0, 0.0, 0.0)
        self._pt = 0.0
        self._wb = (0.0, 0.0, 0.0)
        self._cov_n = 0
        self._cov_dt = 0.0
        self._cov_f = [0.0, 0.0, 0.0]
        self._last_aid_t = 0.0
        # Aiding accumulators over one update window.
        self._acc_n = 0
        self._acc = [0.0] * 12  # v_ins(3), v_aid(3), C·x̂·V(3), speed max, rate max, unused
        self._acc_w = [0.0, 0.0, 0.0, 0.0]  # Σ corrected gyro (3), steps
        self._acc_k = [0.0, 0.0]  # Σ corrected KVH rate, samples
        # Predictor: pre-integrals and ring buffer, and the base from the last filter step.
        # It must hold the filter's lag, delay + reorder window (which the bench scales with
        # its speed), and some: the re-base reads the entry at j.
        self._ring_size = (self._delay + int((2.0 + config.reorder_window_s) * config.imu_rate_hz)
                           + 64)
        self._ring = [_PreIntegral() for _ in range(self._ring_size)]
        self._base = _Base()
        self._std = (0.0,) * 9
        self._published: tuple[float, ...] = ()
        self._dirty = True  # the filter state was corrected since the last re-base
        self._std_dirty = True  # the covariance changed since the standard deviations
        # What the predictor published for each raw index, and the running mean square of its
        # difference from the filter once the filter gets there (N, E, D, vN, vE, vD, yaw):
        # the published pose's error is that difference plus the filter's own error.
        self._pub_ring = [_Published() for _ in range(self._ring_size)]
        self._pred_var = [0.0] * 7
        self._amb = config.filter.accel_bias  # horizontal accelerometer-bias sigma (m/s²)
        self._std_t = -math.inf
        self._since_rebase = 0

    # ------------------------------------------------------------------ public streaming API
    @property
    def delay_samples(self) -> int:
        return self._delay

    def push_imu(self, s: ImuSample) -> Estimate | None:
        """One raw IMU sample; returns the pose now (None while initializing/aligning)."""
        row = self._imu(s.t, s.ax, s.ay, s.az, s.gx, s.gy, s.gz)
        return None if row is None else self._estimate(row)

    def push_yaw_gyro(self, s: YawGyroSample) -> None:
        self._yaw(s.t, s.rate_rad_s, s.valid)

    def push_wheels(self, s: WheelSample) -> None:
        self._wheel(s.t, s.left_rad_s, s.right_rad_s, s.valid)

    @property
    def last_estimate(self) -> Estimate | None:
        """The most recently published pose (None before alignment has ended)."""
        return self._estimate(self._published) if self._published else None

    def status(self) -> dict[str, object]:
        """Filter health for the 1 Hz status message: state, counters, biases, lag."""
        return {
            "state": str(self.state),
            "mode": self.config.filter.mode,
            "mcra": self.config.mcra,
            "delay_s": self._horizon_s,
            "filter_lag_s": (self._last_t - self._tj) if self.nav is not None else None,
            "counters": self.counters.as_dict(),
            "biases": self.biases(),
        }

    def set_pose(self, heading_rad: float) -> None:
        """Heading from a ``set_pose`` message: the initial heading before alignment ends; a
        heading reset of the filter (and of the KVH reference) afterwards."""
        nav, ekf = self.nav, self.ekf
        if nav is None or ekf is None:
            self.config.initial_heading_deg = heading_rad / _DEG
            return
        d = math.remainder(heading_rad - nav.euler()[2], 2.0 * math.pi)
        nav.correct(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, d)
        # The vehicle moves along its body: its velocity turns with the heading.
        cd, sd = math.cos(d), math.sin(d)
        nav.vn, nav.ve = cd * nav.vn - sd * nav.ve, sd * nav.vn + cd * nav.ve
        self._yaw_k += d
        # The new heading is known to the configured initial accuracy, uncorrelated.
        var = self.config.filter.init_heading_std ** 2
        for i in (A0 + 2, EK) if self._extended else (A0 + 2,):
            ekf.P[i, :] = 0.0
            ekf.P[:, i] = 0.0
            ekf.P[i, i] = var
        if self._extended:
            ekf.P[EK, A0 + 2] = ekf.P[A0 + 2, EK] = -var
        self._dirty = self._std_dirty = True
        self._rebase()

    def set_position(self, latitude_rad: float | None = None, longitude_rad: float | None = None,
                     height_m: float | None = None) -> None:
        """Position from a ``set_pose`` message (a part given as None stays as it is).

        Before alignment ends: where navigation starts (instead of the configured origin; NED
        stays about the origin). Afterwards: the pose now moves there — the delayed filter by
        the same offset, so the motion since its time is kept — and the position is known to
        the configured initial accuracy, uncorrelated.
        """
        nav, ekf = self.nav, self.ekf
        if nav is None or ekf is None:
            lat, lon, h = self._start_position
            self._start_position = (lat if latitude_rad is None else latitude_rad,
                                    lon if longitude_rad is None else longitude_rad,
                                    h if height_m is None else height_m)
            return
        row = self._published
        lat, lon, h = (row[23], row[24], row[25]) if row else (nav.lat, nav.lon, nav.h)
        if latitude_rad is not None:
            nav.lat += latitude_rad - lat
        if longitude_rad is not None:
            nav.lon += longitude_rad - lon
        if height_m is not None:
            nav.h += height_m - h
        var = self.config.filter.init_position_std ** 2
        for i, given in enumerate((latitude_rad, longitude_rad, height_m)):  # north, east, down
            if given is not None:
                ekf.P[P0 + i, :] = 0.0
                ekf.P[:, P0 + i] = 0.0
                ekf.P[P0 + i, P0 + i] = var
        sl = math.sin(nav.lat)
        nav.rm, nav.rn = radii(sl)
        nav.g = gravity(sl, nav.h)
        self._dirty = self._std_dirty = True
        self._rebase()

    # ------------------------------------------------------------------ aiding arrival
    def _yaw(self, t: float, rate: float, valid: bool) -> None:
        c = self.counters
        c.yaw += 1
        if not (valid and math.isfinite(t) and math.isfinite(rate)):
            c.yaw_invalid += 1
            return
        if t <= self._yaw_last_t:
            c.yaw_backwards += 1
            return
        self._yaw_last_t = t
        if self.nav is None:
            if self._aligning(t):
                self._kvh_sum += rate
                self._kvh_n += 1
            if t <= self._align_end:
                return
        elif t <= self._tj:
            c.yaw_late += 1
            return
        self._yaw_q.append((t, rate))

    def _wheel(self, t: float, left: float, right: float, valid: bool) -> None:
        c = self.counters
        c.wheels += 1
        if not (valid and math.isfinite(t) and math.isfinite(left) and math.isfinite(right)):
            c.wheels_invalid += 1
            return
        if t <= self._wheel_last_t:
            c.wheels_backwards += 1
            return
        self._wheel_last_t = t
        if self.nav is None:
            if t <= self._align_end:
                return
        elif t <= self._tj:
            c.wheels_late += 1
            return
        self._wheel_q.append((t, left, right))

    def _aligning(self, t: float) -> bool:
        start = self._align_start
        return (start is None or t >= start) and t <= self._align_end

    # ------------------------------------------------------------------ IMU
    def _imu(self, t: float, ax: float, ay: float, az: float, gx: float, gy: float, gz: float
             ) -> tuple[float, ...] | None:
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
        if self.nav is None:
            if self._align_end == math.inf:
                self._align_end = t + self.config.alignment_duration_s
                if self._align_start is None:
                    self._align_start = t
            if self._aligning(t):
                self.state = NavState.ALIGNING
                self._aligner.add(ax, ay, az, gx, gy, gz)
            for _ in self._denoiser.push_sample([ax, ay, az]):
                self._den_next += 1
            if t < self._align_end or self._aligner.samples == 0:
                return None
            self._start(k, t)
            self._predict(k, t, dt, ax, ay, az, gx, gy, gz)
            return self._publish(k, t)
        self._predict(k, t, dt, ax, ay, az, gx, gy, gz)
        self._raw.append((k, t, gx, gy, gz))
        out = self._denoiser.push_sample([ax, ay, az])
        if out.shape[0]:
            for a in out.tolist():
                if self._den_next > self._j:
                    self._den.append((a[0], a[1], a[2]))
                self._den_next += 1
        raw, den = self._raw, self._den
        window = self.config.reorder_window_s
        limit = k - self._delay
        while raw and den and raw[0][0] <= limit and t - raw[0][1] >= window:
            rk, rt, rgx, rgy, rgz = raw.popleft()
            fx, fy, fz = den.popleft()
            self._filter_step(rk, rt, fx, fy, fz, rgx, rgy, rgz)
        return self._publish(k, t)

    # ------------------------------------------------------------------ start of navigation
    def _start(self, k: int, t: float) -> None:
        cfg = self.config
        fp = cfg.filter
        lat0, lon0, h0 = self._start_position
        al = self._aligner.solve(lat0, cfg.initial_heading_deg * _DEG)
        self.alignment = al
        self._bg = list(al.gyro_bias_rad_s)
        q = euler_quat(al.roll_rad, al.pitch_rad, al.yaw_rad)
        self.nav = Strapdown(q, (0.0, 0.0, 0.0), lat0, lon0, h0)
        # Residual gyro bias: the mean of the alignment span is good to ARW/√T.
        span = max(al.samples / cfg.imu_rate_hz, 1.0)
        bias_std = math.hypot(fp.gyro_arw / math.sqrt(span), 0.1 * fp.gyro_bias)
        tilt_std = max(fp.accel_bias / self.nav.g, 1e-4)
        self.ekf = ErrorStateEkf(fp, tilt_std, bias_std)
        # KVH: its mean while stationary less the Earth rate about body z is its bias.
        c = quat_to_dcm(*q)
        ez = c[2] * _OMEGA * math.cos(lat0) - c[8] * _OMEGA * math.sin(lat0)
        if self._kvh_n:
            self._bk = self._kvh_sum / self._kvh_n - ez
        self._yaw_k = al.yaw_rad
        self._yaw_k_t = t
        self._yaw_seen = False
        self._j = k
        self._tj = t
        self._pt = t
        self._pv = (0.0, 0.0, 0.0)
        self._last_aid_t = t
        # Aiding samples from before the first filter time cannot be fused any more.
        while self._wheel_q and self._wheel_q[0][0] <= t:
            self._wheel_q.popleft()
            self.counters.wheels_late += 1
        while self._yaw_q and self._yaw_q[0][0] <= t:
            self._yaw_q.popleft()
            self.counters.yaw_late += 1
        self._ring[k % self._ring_size].reset(t)
        self._rebase()
        self.state = NavState.NAVIGATING
        log.info("aligned: roll %.3f deg pitch %.3f deg heading %.3f deg over %d samples",
                 al.roll_rad / _DEG, al.pitch_rad / _DEG, al.yaw_rad / _DEG, al.samples)

    # ------------------------------------------------------------------ output predictor
    def _predict(self, k: int, t: float, dt: float, ax: float, ay: float, az: float,
                 gx: float, gy: float, gz: float) -> None:
        if k == self._j:  # the alignment sample itself is the base
            return
        bg, ba, base = self._bg, self._ba, self._base
        ring, size = self._ring, self._ring_size
        p = ring[(k - 1) % size]  # the sample before: the predictor runs on every sample
        qw, qx, qy, qz = p.qw, p.qx, p.qy, p.qz
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_to_dcm(qw, qx, qy, qz)
        # Earth rate is fixed in the pre-integration frame; seen from the body it turns.
        ex, ey, ez = base.ex, base.ey, base.ez
        tx = (gx - bg[0] - (c00 * ex + c10 * ey + c20 * ez)) * dt
        ty = (gy - bg[1] - (c01 * ex + c11 * ey + c21 * ez)) * dt
        tz = (gz - bg[2] - (c02 * ex + c12 * ey + c22 * ez)) * dt
        vx = (ax - ba[0]) * dt
        vy = (ay - ba[1]) * dt
        vz = (az - ba[2]) * dt
        bx = vx + 0.5 * (ty * vz - tz * vy)
        by = vy + 0.5 * (tz * vx - tx * vz)
        bz = vz + 0.5 * (tx * vy - ty * vx)
        du0 = c00 * bx + c01 * by + c02 * bz
        du1 = c10 * bx + c11 * by + c12 * bz
        du2 = c20 * bx + c21 * by + c22 * bz
        e = ring[k % size]
        e.w0 = p.w0 + (p.u0 + 0.5 * du0) * dt
        e.w1 = p.w1 + (p.u1 + 0.5 * du1) * dt
        e.w2 = p.w2 + (p.u2 + 0.5 * du2) * dt
        e.u0 = p.u0 + du0
        e.u1 = p.u1 + du1
        e.u2 = p.u2 + du2
        a2 = tx * tx + ty * ty + tz * tz
        if a2 < 1e-4:
            pw = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
            kk = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
        else:
            a = math.sqrt(a2)
            pw = math.cos(0.5 * a)
            kk = math.sin(0.5 * a) / a
        px, py, pz = tx * kk, ty * kk, tz * kk
        rw = qw * pw - qx * px - qy * py - qz * pz
        rx = qw * px + qx * pw + qy * pz - qz * py
        ry = qw * py - qx * pz + qy * pw + qz * px
        rz = qw * pz + qx * py - qy * px + qz * pw
        n = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        e.qw, e.qx, e.qy, e.qz = rw * n, rx * n, ry * n, rz * n
        e.t = t

    def _rebase(self) -> None:
        """Take the filter state at ``j`` as the predictor's base."""
        nav = self.nav
        assert nav is not None
        self._dirty = False
        self._since_rebase = 0
        ent = self._ring[self._j % self._ring_size]
        rw, rx, ry, rz = ent.qw, -ent.qx, -ent.qy, -ent.qz  # R_jᵀ
        qw, qx, qy, qz = nav.qw, nav.qx, nav.qy, nav.qz
        bw = qw * rw - qx * rx - qy * ry - qz * rz
        bx = qw * rx + qx * rw + qy * rz - qz * ry
        by = qw * ry - qx * rz + qy * rw + qz * rx
        bz = qw * rz + qx * ry - qy * rx + qz * rw
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = quat_to_dcm(bw, bx, by, bz)
        sl, cl = math.sin(nav.lat), math.cos(nav.lat)
        wn, wd = _OMEGA * cl, -_OMEGA * sl
        rnh, rmh = nav.rn + nav.h, nav.rm + nav.h
        en, ee, ed = nav.ve / rnh, -nav.vn / rmh, -nav.ve * sl / (cl * rnh)
        an, ae, ad = 2.0 * wn + en, ee, 2.0 * wd + ed
        vn, ve, vd = nav.vn, nav.ve, nav.vd
        pn, pe, pd = self._frame.ned(nav.lat, nav.lon, nav.h)
        yaw = quat_euler(qw, qx, qy, qz)[2]
        pub = self._pub_ring[self._j % self._ring_size]
        if pub.k == self._j:
            dyaw = math.remainder(pub.yaw - yaw, 2.0 * math.pi)
            pv = self._pred_var
            a = self.config.predictor_var_gain
            for i, dv in enumerate((pub.n - pn, pub.e - pe, pub.d - pd, pub.vn - nav.vn,
                                    pub.ve - nav.ve, pub.vd - nav.vd, dyaw)):
                e2 = dv * dv
                # Quick to grow (motion starts), slow to forget.
                pv[i] += (a * 10.0 if e2 > pv[i] else a) * (e2 - pv[i])
            self._std_dirty = True
        # The published sigmas change slowly: refresh them at most every ``std_every_s``.
        if self._std_dirty and self._tj - self._std_t >= self.config.std_every_s:
            self._update_std()
            self._std_dirty = False
            self._std_t = self._tj
        b = self._base
        b.bw, b.bx, b.by, b.bz = bw, bx, by, bz
        b.m00, b.m01, b.m02, b.m10, b.m11, b.m12 = m00, m01, m02, m10, m11, m12
        b.m20, b.m21, b.m22 = m20, m21, m22
        b.vn, b.ve, b.vd = vn, ve, vd
        b.gn = -(ae * vd - ad * ve)
        b.ge = -(ad * vn - an * vd)
        b.gd = nav.g - (an * ve - ae * vn)
        b.pn, b.pe, b.pd = pn, pe, pd
        b.pre.copy_from(ent)  # a copy: the ring entry is reused once the ring comes round
        b.lat, b.lon, b.h, b.rmh, b.rnh_cos = nav.lat, nav.lon, nav.h, rmh, rnh * cl
        b.an, b.ae, b.ad, b.g = an, ae, ad, nav.g
        b.yaw = yaw
        b.accel_bias_std = self._amb
        # Earth rate in the pre-integration frame (Mᵀ ω_ie), removed from the raw gyros.
        b.ex, b.ey, b.ez = m00 * wn + m20 * wd, m01 * wn + m21 * wd, m02 * wn + m22 * wd

    def _publish(self, k: int, t: float) -> tuple[float, ...] | None:
        b = self._base
        ent = self._ring[k % self._ring_size]
        pj = b.pre
        m00, m01, m02, m10, m11, m12 = b.m00, b.m01, b.m02, b.m10, b.m11, b.m12
        m20, m21, m22 = b.m20, b.m21, b.m22
        vn, ve, vd = b.vn, b.ve, b.vd
        uj0, uj1, uj2 = pj.u0, pj.u1, pj.u2
        d = ent.t - pj.t
        du0, du1, du2 = ent.u0 - uj0, ent.u1 - uj1, ent.u2 - uj2
        dw0 = ent.w0 - pj.w0 - uj0 * d
        dw1 = ent.w1 - pj.w1 - uj1 * d
        dw2 = ent.w2 - pj.w2 - uj2 * d
        hd2 = 0.5 * d * d
        dn = vn * d + m00 * dw0 + m01 * dw1 + m02 * dw2 + b.gn * hd2
        de = ve * d + m10 * dw0 + m11 * dw1 + m12 * dw2 + b.ge * hd2
        dd = vd * d + m20 * dw0 + m21 * dw1 + m22 * dw2 + b.gd * hd2
        # Coriolis on the velocity: ∫ a × v dt = a × (displacement), exact when turning.
        an, ae, ad = b.an, b.ae, b.ad
        ovn = vn + m00 * du0 + m01 * du1 + m02 * du2 - (ae * dd - ad * de)
        ove = ve + m10 * du0 + m11 * du1 + m12 * du2 - (ad * dn - an * dd)
        ovd = vd + m20 * du0 + m21 * du1 + m22 * du2 + b.g * d - (an * de - ae * dn)
        bw, bx, by, bz = b.bw, b.bx, b.by, b.bz
        rw, rx, ry, rz = ent.qw, ent.qx, ent.qy, ent.qz
        qw = bw * rw - bx * rx - by * ry - bz * rz
        qx = bw * rx + bx * rw + by * rz - bz * ry
        qy = bw * ry - bx * rz + by * rw + bz * rx
        qz = bw * rz + bx * ry - by * rx + bz * rw
        roll, pitch, yaw = quat_euler(qw, qx, qy, qz)
        lat = b.lat + dn / b.rmh
        lon = b.lon + de / b.rnh_cos
        h = b.h - dd
        s = self._std
        s0, s1, s3, s4 = s[0], s[1], s[3], s[4]
        # Turning over the horizon uncovers the accelerometer-bias/tilt ambiguity that the
        # raw-IMU prediction carries: its error grows with 2|sin(Δψ/2)|.
        turn = 2.0 * abs(math.sin(0.5 * (yaw - b.yaw))) * b.accel_bias_std
        if turn > 0.0:
            xv, xp = turn * d, turn * hd2
            xv2, xp2 = xv * xv, xp * xp
            s0, s1 = math.sqrt(s0 * s0 + xp2), math.sqrt(s1 * s1 + xp2)
            s3, s4 = math.sqrt(s3 * s3 + xv2), math.sqrt(s4 * s4 + xv2)
        n, e, down = b.pn + dn, b.pe + de, b.pd + dd
        row = (t, n, e, down, ovn, ove, ovd, roll, pitch, yaw,
               s0, s1, s[2], s3, s4, s[5], s[6], s[7], s[8], qw, qx, qy, qz, lat, lon, h)
        if not math.isfinite(sum(row)):
            self.counters.nonfinite_estimates += 1
            self.state = NavState.LOST
            return None
        self.counters.published += 1
        if (not self.config.free and self.state == NavState.NAVIGATING
                and self._tj - self._last_aid_t > self.config.degraded_after_s):
            self.state = NavState.DEGRADED
        self._published = row
        pub = self._pub_ring[k % self._ring_size]
        pub.k, pub.n, pub.e, pub.d, pub.vn, pub.ve, pub.vd, pub.yaw = (
            k, n, e, down, ovn, ove, ovd, yaw)
        return row

    def _estimate(self, r: tuple[float, ...]) -> Estimate:
        return Estimate(r[0], r[1], r[2], r[3], r[23], r[24], r[25], r[4], r[5], r[6],
                        r[19], r[20], r[21], r[22], r[7], r[8], r[9], r[10], r[11], r[12],
                        r[13], r[14], r[15], r[16], r[17], r[18], self.state)

    # ------------------------------------------------------------------ delayed filter
    def _filter_step(self, k: int, t: float, ax: float, ay: float, az: float,
                     gx: float, gy: float, gz: float) -> None:
        nav, ekf = self.nav, self.ekf
        assert nav is not None and ekf is not None
        self.counters.filter_steps += 1
        dt = t - self._tj
        bg, ba = self._bg, self._ba
        wx, wy, wz = gx - bg[0], gy - bg[1], gz - bg[2]
        self._pv = (nav.vn, nav.ve, nav.vd)
        self._pt = self._tj
        nav.step(dt, wx * dt, wy * dt, wz * dt, (ax - ba[0]) * dt, (ay - ba[1]) * dt,
                 (az - ba[2]) * dt)
        self._wb = (wx, wy, wz)
        self._j, self._tj = k, t
        cf = self._cov_f
        cf[0] += nav.fn * dt
        cf[1] += nav.fe * dt
        cf[2] += nav.fd * dt
        self._cov_dt += dt
        self._cov_n += 1
        aw = self._acc_w
        aw[0] += wx
        aw[1] += wy
        aw[2] += wz
        aw[3] += 1.0
        if dt > self.config.max_gap_s:
            self._propagate()
            ekf.inflate(dt)
        elif self._cov_n >= self.config.cov_every:
            self._propagate()
        wq, yq = self._wheel_q, self._yaw_q
        if not self.config.free and ((wq and wq[0][0] <= t) or (yq and yq[0][0] <= t)):
            self._consume_aiding(t)
        self._since_rebase += 1
        if self._dirty or self._since_rebase >= self.config.rebase_every:
            self._rebase()

    def _propagate(self) -> None:
        nav, ekf = self.nav, self.ekf
        assert nav is not None and ekf is not None
        T = self._cov_dt
        if T <= 0.0:
            return
        cf = self._cov_f
        lat = nav.lat
        w_ie = (_OMEGA * math.cos(lat), 0.0, -_OMEGA * math.sin(lat))
        c = quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz)
        gg = 2.0 * nav.g / (earth.A_M + nav.h) if self._extended else 0.0
        ekf.propagate(T, cf[0] / T, cf[1] / T, cf[2] / T, c, w_ie, nav.nav_rate(), gg)
        cf[0] = cf[1] = cf[2] = 0.0
        self._cov_dt = 0.0
        self._cov_n = 0
        self._std_dirty = True

    def _consume_aiding(self, t: float) -> None:
        wq, yq = self._wheel_q, self._yaw_q
        while (wq and wq[0][0] <= t) or (yq and yq[0][0] <= t):
            if wq and wq[0][0] <= t and (not yq or yq[0][0] > t or wq[0][0] <= yq[0][0]):
                self._wheel_sample(*wq.popleft())
            else:
                self._yaw_sample(*yq.popleft())

    def _yaw_sample(self, t: float, rate: float) -> None:
        nav = self.nav
        assert nav is not None
        roll, pitch, _ = nav.euler()
        c = quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz)
        win = nav.nav_rate()
        # Body rates relative to NED: remove C_bⁿᵀ ω_in; then the ZYX yaw rate.
        ry = self._wb[1] - (c[1] * win[0] + c[4] * win[1] + c[7] * win[2])
        rz = rate - self._bk - (c[2] * win[0] + c[5] * win[1] + c[8] * win[2])
        yaw_rate = (math.sin(roll) * ry + math.cos(roll) * rz) / math.cos(pitch)
        # KVH samples are the mean rate since the previous one (rate or incremental mode).
        self._yaw_k += yaw_rate * (t - self._yaw_k_t)
        self._yaw_seen = True
        self._yaw_k_t = t
        self._yaw_k_rate = yaw_rate
        ak = self._acc_k
        ak[0] += rate - self._bk
        ak[1] += 1.0
        if self._acc_n == 0 and ak[1] >= 2 * self.config.update_every:
            self._update(t)  # no wheel samples (stopped or failed): heading alone

    def _wheel_sample(self, t: float, left: float, right: float) -> None:
        nav = self.nav
        assert nav is not None
        cfg = self.config
        geo = cfg.vehicle
        r = geo.wheel_radius_m
        c = quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz)
        if self._extended:
            speed = 0.5 * r * (left + right)
            wx, wy, wz = self._wb
            # The point that moves only along body x is the road contact under the axle
            # centre, one wheel radius below it.
            vx, vy, vz = imu_velocity(speed * (1.0 + self._scale), wx, wy, wz,
                                      geo.imu_forward_m, geo.imu_right_m,
                                      geo.imu_down_m - r)
        else:
            speed = 0.5 * r * (left + right)
            vx, vy = planar_velocity(left, right, r, geo.rear_track_m, geo.imu_forward_m,
                                     geo.imu_right_m)
            vz = 0.0
        # INS velocity interpolated to the wheel time: encoder rates are tick counts over the
        # last wheel interval, so they belong to its middle.
        span = self._tj - self._pt
        te = t - cfg.wheel_time_offset_s
        a = min(max((te - self._pt) / span, -1.0), 1.0) if span > 0 else 1.0
        pv = self._pv
        acc = self._acc
        acc[0] += pv[0] + (nav.vn - pv[0]) * a
        acc[1] += pv[1] + (nav.ve - pv[1]) * a
        acc[2] += pv[2] + (nav.vd - pv[2]) * a
        acc[3] += c[0] * vx + c[1] * vy + c[2] * vz
        acc[4] += c[3] * vx + c[4] * vy + c[5] * vz
        acc[5] += c[6] * vx + c[7] * vy + c[8] * vz
        acc[6] += c[0] * speed
        acc[7] += c[3] * speed
        acc[8] += c[6] * speed
        acc[9] = max(acc[9], abs(speed))
        wx, wy, wz = self._wb
        acc[10] = max(acc[10], math.sqrt(wx * wx + wy * wy + wz * wz))
        self._acc_n += 1
        if self._acc_n >= cfg.update_every:
            self._update(t)

    def _update(self, t: float) -> None:
        nav, ekf = self.nav, self.ekf
        assert nav is not None and ekf is not None
        cfg, fp = self.config, self.config.filter
        self._propagate()
        n = self._acc_n
        acc = self._acc
        inv = 1.0 / n if n else 0.0
        c = quat_to_dcm(nav.qw, nav.qx, nav.qy, nav.qz)
        cm = np.array(c).reshape(3, 3)
        states = ekf.n
        stationary = (self._extended and n > 0 and acc[9] < cfg.zupt_speed_mps
                      and acc[10] < cfg.zupt_rate_rad_s)
        rows: list[np.ndarray] = []
        zs: list[float] = []
        rs: list[float] = []
        rblock: np.ndarray | None = None
        # Velocity: INS minus aiding (eq. 26), in NED.
        zv = [(acc[0] - acc[3]) * inv, (acc[1] - acc[4]) * inv, (acc[2] - acc[5]) * inv]
        hv = np.zeros((3, states))
        hv[0, 3] = hv[1, 4] = hv[2, 5] = 1.0
        if stationary:
            zv = [acc[0] * inv, acc[1] * inv, acc[2] * inv]
            rblock = np.eye(3) * fp.zupt_speed_std ** 2
            self.counters.zupts += 1
        else:
            if self._extended:
                van = np.array([acc[3], acc[4], acc[5]]) * inv
                # z = δv + φ × (C v_b) - C x̂ V δs
                hv[:, A0:A0 + 3] = -np.array([[0.0, -van[2], van[1]], [van[2], 0.0, -van[0]],
                                              [-van[1], van[0], 0.0]])
                hv[:, SC] = -np.array([acc[6], acc[7], acc[8]]) * inv
            rb = np.diag([fp.wheel_speed_std ** 2, fp.lateral_std ** 2,
                          fp.vertical_std ** 2]) * inv
            rblock = cm @ rb @ cm.T
        if n:
            rows.append(hv)
            zs.extend(zv)
        # Heading: INS yaw minus the KVH-integrated yaw (eq. 27-28).
        # The KVH heading at the INS state's time tj, not at the aiding sample's time t: a wheel
        # frame between two IMU samples is fused at the next one, up to an IMU interval later
        # (in a turn that difference alone was enough to gate the update).
        use_yaw = self._yaw_seen and self._tj - self._yaw_k_t <= cfg.yaw_stale_s
        if use_yaw:
            _roll, pitch, yaw = nav.euler()
            yaw_k = self._yaw_k + self._yaw_k_rate * (self._tj - self._yaw_k_t)
            zy = math.remainder(yaw - yaw_k, 2.0 * math.pi)
            hy = np.zeros((1, states))
            if self._extended:
                tp = math.tan(pitch)
                hy[0, A0] = -tp * math.cos(yaw)
                hy[0, A0 + 1] = -tp * math.sin(yaw)
                hy[0, A0 + 2] = -1.0
                hy[0, EK] = -1.0
                ry = fp.kvh_yaw_std ** 2
            else:
                hy[0, A0 + 2] = -1.0
                ry = fp.yaw_std ** 2
            rows.append(hy)
            zs.append(zy)
            rs.append(ry)
        if stationary:
            # Zero rate: corrected gyros read the Earth rate, the KVH likewise.
            aw, ak = self._acc_w, self._acc_k
            win = (_OMEGA * math.cos(nav.lat), 0.0, -_OMEGA * math.sin(nav.lat))
            eb = cm.T @ np.array(win)
            if aw[3] > 0:
                hz = np.zeros((3, states))
                hz[0, BG0] = hz[1, BG0 + 1] = hz[2, BG0 + 2] = -1.0
                rows.append(hz)
                zs.extend([aw[0] / aw[3] - eb[0], aw[1] / aw[3] - eb[1], aw[2] / aw[3] - eb[2]])
                rs.extend([fp.zupt_rate_std ** 2 / aw[3]] * 3)
            if ak[1] > 0:
                hk = np.zeros((1, states))
                hk[0, BK] = -1.0
                rows.append(hk)
                zs.append(ak[0] / ak[1] - eb[2])
                rs.append(4.0 * fp.kvh_arw ** 2 * 100.0 / ak[1])
        self._reset_window()
        if not rows:
            return
        H = np.vstack(rows)
        m = H.shape[0]
        R = np.zeros((m, m))
        first = 3 if n else 0
        if n:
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
            self._last_aid_t = t
            if self.state == NavState.DEGRADED:
                self.state = NavState.NAVIGATING
        self._feedback(dx)

    def _feedback(self, dx: FloatArray) -> None:
        nav = self.nav
        assert nav is not None
        d = dx.tolist()
        nav.correct(d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8])
        if self._extended:
            bg, ba = self._bg, self._ba
            for i in range(3):
                bg[i] -= d[BG0 + i]
                ba[i] -= d[BA0 + i]
            self._bk -= d[BK]
            self._yaw_k -= d[EK]
            self._scale -= d[SC]
        self._dirty = self._std_dirty = True

    def _reset_window(self) -> None:
        self._acc_n = 0
        self._acc = [0.0] * 12
        self._acc_w = [0.0, 0.0, 0.0, 0.0]
        self._acc_k = [0.0, 0.0]

    def _update_std(self) -> None:
        nav, ekf = self.nav, self.ekf
        assert nav is not None and ekf is not None
        # The published pose is the filter's carried forward over the horizon: so is its
        # covariance (the bias uncertainty in particular grows into velocity and position).
        P = ekf.horizon(self._horizon_s)
        d = np.sqrt(np.maximum(np.diag(P)[:9], 0.0)).tolist()
        _, pitch, yaw = nav.euler()
        cy, sy = math.cos(yaw), math.sin(yaw)
        # Roll and pitch errors from the level components of φ, yaw error -φ_D - tanβ(...).
        a = np.array([[-cy, -sy, 0.0], [sy, -cy, 0.0],
                      [-math.tan(pitch) * cy, -math.tan(pitch) * sy, -1.0]])
        pa = a @ P[A0:A0 + 3, A0:A0 + 3] @ a.T
        att = np.sqrt(np.maximum(np.diag(pa), 0.0)).tolist()
        if self._extended:
            self._amb = math.sqrt(max(ekf.P[BA0, BA0], ekf.P[BA0 + 1, BA0 + 1], 0.0))
        pv = self._pred_var
        self._std = (math.sqrt(d[0] ** 2 + pv[0]), math.sqrt(d[1] ** 2 + pv[1]),
                     math.sqrt(d[2] ** 2 + pv[2]), math.sqrt(d[3] ** 2 + pv[3]),
                     math.sqrt(d[4] ** 2 + pv[4]), math.sqrt(d[5] ** 2 + pv[5]),
                     att[0], att[1], math.sqrt(att[2] ** 2 + pv[6]))

    # ------------------------------------------------------------------ diagnostics
    def biases(self) -> dict[str, float]:
        return {"gyro_x": self._bg[0], "gyro_y": self._bg[1], "gyro_z": self._bg[2],
                "accel_x": self._ba[0], "accel_y": self._ba[1], "accel_z": self._ba[2],
                "kvh": self._bk, "odometer_scale": self._scale}


def replay(dataset: Dataset, config: PipelineConfig, progress: object = None
           ) -> tuple[FloatArray, Pipeline]:
    """Batch path over a dataset: (n, 19) published poses (POSES_COLUMNS, degrees) and the
    pipeline (for counters). The same calls in the same order as a streaming run fed in time
    order (aiding samples before an IMU sample of the same time), so the output is
    bit-identical to it."""
    pipe = Pipeline(config)
    imu, yg, wh = dataset.imu, dataset.yaw_gyro, dataset.wheels
    # Aiding events merged by time (KVH before wheels at equal times), then, for each IMU
    # sample, the aiding events up to its time.
    a_times = np.concatenate([yg[:, 0], wh[:, 0]])
    order = np.argsort(a_times, kind="stable")
    # Columns as lists (a few big lists, not one small list per row: cheaper to build).
    yt, yr = yg[:, 0].tolist(), yg[:, 1].tolist()
    wt, wl, wr = wh[:, 0].tolist(), wh[:, 1].tolist(), wh[:, 2].tolist()
    it, iax, iay, iaz, igx, igy, igz = imu[:, :7].T.tolist()
    ny = len(yt)
    events: list[int] = order.tolist()  # < ny: a KVH sample, else wheel sample (index - ny)
    upto: list[int] = np.searchsorted(a_times[order], imu[:, 0], side="right").tolist()
    upto.append(len(events))  # after the last IMU sample: the rest
    # The published poses' columns as raw doubles: keeping 26-tuples of float objects alive
    # made every garbage collection walk them.
    out = array("d")
    update = getattr(progress, "update", None)
    step = max(len(it) // 50, 1)
    a = 0
    # The pipeline's methods are called directly: compiled, these are native calls.
    for i in range(len(it) + 1):
        end = upto[i]
        while a < end:
            j = events[a]
            if j >= ny:
                j -= ny
                pipe._wheel(wt[j], wl[j], wr[j], True)
            else:
                pipe._yaw(yt[j], yr[j], True)
            a += 1
        if i == len(it):
            break
        row = pipe._imu(it[i], iax[i], iay[i], iaz[i], igx[i], igy[i], igz[i])
        if row is not None:
            out.extend(row[:POSE_WIDTH])
        if update is not None and i % step == 0:
            update(float(i + a))
    if not out:
        return np.empty((0, POSE_WIDTH)), pipe
    poses = np.frombuffer(out, dtype=np.float64).reshape(-1, POSE_WIDTH).copy()
    poses[:, 7:10] /= _DEG
    poses[:, 16:19] /= _DEG
    return poses, pipe


def estimate_row(e: Estimate) -> list[float]:
    """A streaming :class:`Estimate` as a poses.csv row (for comparing the two paths)."""
    return [e.t, e.north_m, e.east_m, e.down_m, e.vn, e.ve, e.vd, e.roll_rad / _DEG,
            e.pitch_rad / _DEG, e.yaw_rad / _DEG, e.std_north_m, e.std_east_m, e.std_down_m,
            e.std_vn, e.std_ve, e.std_vd, e.std_roll_rad / _DEG, e.std_pitch_rad / _DEG,
            e.std_yaw_rad / _DEG]


def consistency(poses: FloatArray, truth: FloatArray) -> dict[str, float]:
    """Fraction of the truth samples at which the true error lies inside three reported
    standard deviations, per position, velocity and heading component (poses.csv layout)."""
    from fusion.metrics import interpolate_to

    start, end = max(poses[0, 0], truth[0, 0]), min(poses[-1, 0], truth[-1, 0])
    ref = truth[(truth[:, 0] >= start) & (truth[:, 0] <= end)]
    est = interpolate_to(ref[:, 0], poses)
    out: dict[str, float] = {}
    for name, col, std_col in (("north", 1, 10), ("east", 2, 11), ("down", 3, 12),
                               ("vn", 4, 13), ("ve", 5, 14), ("vd", 6, 15)):
        std = np.interp(ref[:, 0], poses[:, 0], poses[:, std_col])
        out[name] = float(np.mean(np.abs(est[:, col] - ref[:, col]) <= 3.0 * std))
    err = (est[:, 9] - ref[:, 9] + 180.0) % 360.0 - 180.0
    std = np.interp(ref[:, 0], poses[:, 0], poses[:, 18])
    out["heading"] = float(np.mean(np.abs(err) <= 3.0 * std))
    return out
