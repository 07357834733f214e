"""The fusion pipeline (DESIGN.md 4.4): a thin facade over the parts, samples in, poses out.

For every raw IMU sample ``k``:

1. checks: finite, within the device's range, time increasing (rejected samples are counted
   and go nowhere); before navigation, the start of navigation (:mod:`fusion.start`) watches
   the data for a way in;
2. the output predictor (:mod:`fusion.predictor`) integrates the raw sample;
3. the delayed horizon (:mod:`fusion.horizon`) passes the accelerometers through the denoiser
   (streaming MCRA, or a pass-through) and hands the filter (:mod:`fusion.navfilter`) every
   sample that has become final, with the aiding samples up to its time in time order (an
   outage between two samples is bridged first);
4. the predictor is re-based on the filter after every correction, and the pose for ``k`` is
   published.

Aiding samples are checked (finite, valid, in range, in order) and queued on arrival and
consumed by filter steps, and filter steps depend only on the IMU stream, so the result does not
depend on how the threads interleave as long as each sample arrives within the reorder window:
the batch replay (:mod:`fusion.replay`) and the streaming ``push_*`` calls give bit-identical
output. A filter whose state stops being finite is dropped and navigation starts again.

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
from fusion.ekf import A0, EK, P0, V0, ErrorStateEkf
from fusion.floats import finite
from fusion.horizon import YAW_GYRO, DelayedHorizon, Denoiser, PassThrough
from fusion.mcra import Mcra
from fusion.measurements import Estimate, ImuSample, NavState, WheelSample, YawGyroSample
from fusion.navfilter import NavFilter
from fusion.navstate import Prior, SavedState
from fusion.odometry import yaw_rate
from fusion.pipeline_config import PipelineConfig
from fusion.pose import Pose
from fusion.predictor import OutputPredictor
from fusion.start import (
    UNKNOWN_POSITION_DEGRADED_M,
    UNSEEN_HEADING_DEGRADED_RAD,
    AlignmentResult,
    Initialiser,
    StartInfo,
)
from fusion.strapdown import Strapdown

log = logging.getLogger(__name__)

_DEG = math.pi / 180.0
# What the wheels' yaw rate may differ from the gyro's beyond their quantisation and tyres
# (rad/s): slip in a bend, and the time between the two samples.
WHEEL_YAW_SLACK_RAD_S = 0.1
# Why a pose is degraded (``Pipeline.degraded_reason``), each its own words: the daemon names
# the problem in its status by them.
DEGRADED_IMU_OUTAGE = "imu outage"
DEGRADED_NOT_FUSED = "no velocity aiding fused"
DEGRADED_POSITION_UNKNOWN = "position unknown (a set_pose position heals it)"
DEGRADED_HEADING_UNSEEN = "heading unknown to every aid (a set_pose heading heals it)"

__all__ = ["Denoiser", "PassThrough", "Pipeline", "PipelineConfig", "make_denoiser"]


def make_denoiser(config: PipelineConfig) -> Denoiser:
    if not config.mcra:
        return PassThrough()
    return Mcra(config.mcra_params, channels=3, rate_hz=config.imu_rate_hz)


class Pipeline:
    """Streaming fusion: feed samples with ``push_*`` (or the scalar :meth:`imu`,
    :meth:`wheels`, :meth:`yaw_gyro`); ``push_imu`` returns the current pose. ``prior``: a
    saved state to start from (the daemon's, after a restart)."""

    def __init__(self, config: PipelineConfig, denoiser: Denoiser | None = None,
                 prior: Prior | None = None) -> None:
        self.config = config
        self.counters = Counters()
        self.state = NavState.INITIALIZING
        self.alignment: AlignmentResult | None = None
        self.horizon = DelayedHorizon(denoiser if denoiser is not None else make_denoiser(config),
                                      config.reorder_window_s, self.counters)
        self._horizon_s = self.horizon.delay / config.imu_rate_hz + config.reorder_window_s
        self.frame = LocalFrame(config.origin_latitude_deg * _DEG,
                                config.origin_longitude_deg * _DEG, config.origin_height_m)
        self.initialiser = Initialiser(config, prior)
        self.predictor = self._new_predictor()
        self.filter: NavFilter | None = None
        self.start_info = StartInfo()
        self.degraded_reason = ""
        self.nonfinite_t = math.nan  # when the state last stopped being a number (s)
        self._last_t = -math.inf
        self._k = -1  # raw index of the last accepted IMU sample
        self._since_rebase = 0
        self._nominal_dt = 1.0 / config.imu_rate_hz
        self._pose_tick = -math.inf  # the grid tick of the last pose made
        # The newest encoder counters (saved with the state, to carry it over a restart).
        self._ticks = (-1, -1, 0)
        # The last plausible wheel sample (t, left, right), and one tick as a sample's speed.
        self._last_wheel = (-math.inf, 0.0, 0.0)
        self._wheel_jumps = 0
        geo = config.vehicle
        self._tick_speed = (2.0 * math.pi * geo.wheel_radius_m / geo.ticks_per_rev
                            * config.filter.wheel_rate_hz)
        self._gz = math.nan  # the newest IMU sample's z rate (rad/s; NaN before the first)
        # The last set_position while navigating: the published pose's time and its north,
        # east (m) there (a heading set_pose turns the track since it about it).
        self._fix: tuple[float, float, float] | None = None

    def _new_predictor(self) -> OutputPredictor:
        c = self.config
        return OutputPredictor(self.frame, self.horizon.delay, c.reorder_window_s, c.imu_rate_hz,
                               self._horizon_s, c.predictor_var_gain, c.std_every_s,
                               c.filter.accel_bias, c.max_gap_s, c.filter.max_accel,
                               c.filter.road_tilt_rate)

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
        self.wheels(s.t, s.left_rad_s, s.right_rad_s, s.valid, s.left_ticks, s.right_ticks,
                    s.tick_modulus)

    @property
    def last_estimate(self) -> Estimate | None:
        """The most recently published pose (None before navigation has started)."""
        p = self.predictor
        return p.pose.estimate(self.state) if p.published else None

    def status(self) -> dict[str, object]:
        """Filter health for the 1 Hz status message: state, start, sources, counters."""
        f = self.filter
        return {
            "state": str(self.state),
            "degraded": self.degraded_reason if self.state == NavState.DEGRADED else "",
            "mode": self.config.filter.mode,
            "mcra": self.config.mcra,
            "delay_s": self._horizon_s,
            "filter_lag_s": (self._last_t - f.tj) if f is not None else None,
            # The heading outages left that no aid sees (fusion.unseen_heading), one sigma.
            "unseen_heading_std_deg": (math.degrees(math.sqrt(f.unseen.var_rad2))
                                       if f is not None else None),
            "start": self.start_info.as_dict() if f is not None else {
                "way": "", "words": self._waiting_words(),
                "notes": list(self.initialiser.notes)},
            "sources": {n: s.as_dict() for n, s in f.sources.items()} if f is not None else {},
            "counters": self.counters.as_dict(),
            "biases": self.biases(),
        }

    def _waiting_words(self) -> str:
        init = self.initialiser
        if init.aligning:
            return (f"aligning at rest, {init.aligner.samples / self.config.imu_rate_hz:.1f} "
                    f"of {self.config.alignment_duration_s:.0f} s")
        if init.detector.at_rest() is False and not init.detector.wheels_seen:
            return "moving, waiting for the wheels (an in-motion start needs their speed)"
        return "waiting for data"

    def biases(self) -> dict[str, float]:
        f = self.filter
        if f is None:
            return {"gyro_x": 0.0, "gyro_y": 0.0, "gyro_z": 0.0, "accel_x": 0.0, "accel_y": 0.0,
                    "accel_z": 0.0, "kvh": 0.0, "odometer_scale": 0.0}
        return {"gyro_x": f.bg[0], "gyro_y": f.bg[1], "gyro_z": f.bg[2],
                "accel_x": f.ba[0], "accel_y": f.ba[1], "accel_z": f.ba[2],
                "kvh": f.kvh.bias_rad_s, "odometer_scale": f.scale}

    def snapshot(self, utc: float) -> SavedState | None:
        """The state to keep across a restart: the published pose now, the filter's biases and
        its covariance carried to the same time, the newest encoder counters."""
        f = self.filter
        p = self.predictor
        if f is None or not p.published or self.state == NavState.LOST:
            return None
        pose = p.pose
        P = f.ekf.horizon(self._horizon_s)
        if f.unseen.var_rad2 > 0.0:
            # What the unseen heading did to the track and the velocity so far goes into the
            # saved covariance; the heading's own part is saved apart, to stay unseen.
            nav = f.nav
            var_n, var_e, var_vn, var_ve = f.unseen.variances(nav.lat, nav.lon, nav.h,
                                                              nav.vn, nav.ve)
            for i, var in ((P0, var_n), (P0 + 1, var_e), (V0, var_vn), (V0 + 1, var_ve)):
                P[i, i] += var
        stationary = f.sources["zupt"].last_accept_t >= f.tj - 1.0
        return SavedState(
            t=pose.t, utc=utc, mode=self.config.filter.mode, at_rest=stationary,
            latitude_rad=pose.latitude_rad, longitude_rad=pose.longitude_rad,
            height_m=pose.height_m, quaternion=(pose.qw, pose.qx, pose.qy, pose.qz),
            velocity_ned_mps=(pose.vn, pose.ve, pose.vd),
            gyro_bias_rad_s=(f.bg[0], f.bg[1], f.bg[2]),
            accel_bias_mps2=(f.ba[0], f.ba[1], f.ba[2]), kvh_bias_rad_s=f.kvh.bias_rad_s,
            odometer_scale=f.scale, yaw_rate_rad_s=pose.rate_z_rad_s,
            covariance=(0.5 * (P + P.T)).tolist(), left_ticks=self._ticks[0],
            right_ticks=self._ticks[1], tick_modulus=self._ticks[2],
            unseen_heading_var_rad2=f.unseen.var_rad2)

    def set_pose(self, heading_rad: float) -> None:
        """Heading from a ``set_pose`` message: the initial heading before navigation starts; a
        heading reset of the filter (and of the KVH reference) afterwards, known to the
        configured initial heading accuracy."""
        f = self.filter
        if f is None:
            self.initialiser.set_heading(heading_rad)
            return
        nav, ekf = f.nav, f.ekf
        if f.unseen.var_rad2 > 0.0:
            # The heading is known again; the track the unseen heading turned stays as far off.
            var_n, var_e, _, _ = f.unseen.variances(nav.lat, nav.lon, nav.h, nav.vn, nav.ve)
            ekf.inflate(P0, var_n)
            ekf.inflate(P0 + 1, var_e)
            f.unseen.clear()
        # The heading is the truck's now: the turn from the delayed filter's time to now (the
        # prediction's) stays, the filter turns by the difference from the prediction.
        pub = self.predictor
        if pub.published:
            pub.publish(self._k, self._last_t)
            now_yaw = pub.pose.yaw_rad
            n_before, e_before = pub.pose.north_m, pub.pose.east_m
        else:
            now_yaw = nav.euler()[2]
            n_before = e_before = 0.0
        d = math.remainder(heading_rad - now_yaw, 2.0 * math.pi)
        nav.correct(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, d)
        # The vehicle moves along its body: its velocity turns with the heading.
        cd, sd = math.cos(d), math.sin(d)
        nav.vn, nav.ve = cd * nav.vn - sd * nav.ve, sd * nav.vn + cd * nav.ve
        f.kvh.yaw_rad += d
        var = self.config.filter.init_heading_std ** 2
        ekf.decouple(A0 + 2, var)
        if self.config.filter.extended:
            ekf.decouple(EK, var)
            ekf.P[EK, A0 + 2] = ekf.P[A0 + 2, EK] = -var
        else:
            f.kvh.start(f.kvh.yaw_rad, f.tj, var)
        f.corrected = f.cov_changed = f.jumped = True
        self._rebase()
        if pub.published:
            # The pose now, turned with the filter: where a set_position next moves it from.
            pub.publish(self._k, self._last_t)
            fix = self._fix
            if fix is not None and fix[0] > f.tj:
                # A position was given since the delayed filter's time: the track turns about
                # it, not about the filter (which turned the stretch before it too: 49 m off
                # with a position given 1 s before the heading, at 15 m/s).
                _, n_fix, e_fix = fix
                dn, de = n_before - n_fix, e_before - e_fix
                north = n_fix + cd * dn - sd * de - pub.pose.north_m
                east = e_fix + sd * dn + cd * de - pub.pose.east_m
                nav.moved_by(north, east, 0.0)
                self._rebase()
                pub.publish(self._k, self._last_t)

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
            self.initialiser.set_position(lat if latitude_rad is None else latitude_rad,
                                          lon if longitude_rad is None else longitude_rad,
                                          h if height_m is None else height_m)
            return
        nav, ekf = f.nav, f.ekf
        pub = self.predictor
        if pub.published:
            pub.publish(self._k, self._last_t)  # the pose now, not the last one on the grid
            lat, lon, h = pub.pose.latitude_rad, pub.pose.longitude_rad, pub.pose.height_m
        else:
            lat, lon, h = nav.lat, nav.lon, nav.h
        nav.moved_to(nav.lat + (0.0 if latitude_rad is None else latitude_rad - lat),
                     nav.lon + (0.0 if longitude_rad is None else longitude_rad - lon),
                     nav.h + (0.0 if height_m is None else height_m - h))
        if latitude_rad is not None or longitude_rad is not None:
            f.unseen.reanchor(nav.lat, nav.lon, nav.h)
        var = self.config.filter.init_position_std ** 2
        for i, given in enumerate((latitude_rad, longitude_rad, height_m)):  # north, east, down
            if given is not None:
                ekf.decouple(P0 + i, var)
        f.corrected = f.cov_changed = f.jumped = True
        self._rebase()
        if pub.published and (latitude_rad is not None or longitude_rad is not None):
            pub.publish(self._k, self._last_t)
            self._fix = (pub.pose.t, pub.pose.north_m, pub.pose.east_m)

    # ------------------------------------------------------------------ samples
    def yaw_gyro(self, t: float, rate: float, valid: bool) -> None:
        """One KVH sample (rad/s about vehicle z)."""
        if not self.horizon.accept_yaw(t, rate, valid):
            return
        if abs(rate) > self.config.filter.kvh_range:
            self.counters.yaw_out_of_range += 1
            return
        if self.filter is None:
            self.initialiser.yaw(t, rate)
            return
        self.horizon.queue_yaw(t, rate)

    def wheels(self, t: float, left: float, right: float, valid: bool, left_ticks: int = -1,
               right_ticks: int = -1, modulus: int = 0) -> None:
        """One rear-wheel sample (rad/s; the raw counters where the source has them)."""
        if modulus > 0:
            self._ticks = (left_ticks, right_ticks, modulus)
        if not self.horizon.accept_wheels(t, left, right, valid):
            return
        fp = self.config.filter
        r = self.config.vehicle.wheel_radius_m
        if abs(left) * r > fp.max_speed or abs(right) * r > fp.max_speed:
            self.counters.wheels_implausible += 1
            return
        # A wheel cannot change its speed faster than the truck can accelerate (plus the
        # encoders' quantisation: two ticks per sample); a sample that does is an outlier.
        # Three such in a row: the odd one was the sample they are compared with.
        t0, l0, r0 = self._last_wheel
        if t0 > -math.inf and self._wheel_jumps < 3:
            allowed = (fp.max_accel * (t - t0) + 2.0 * self._tick_speed) / r
            if abs(left - l0) > allowed or abs(right - r0) > allowed:
                self.counters.wheels_implausible += 1
                self._wheel_jumps += 1
                return
        self._wheel_jumps = 0
        self._last_wheel = (t, left, right)
        # The wheels turn the truck at their speed difference over the track: a sample that
        # turns it otherwise than the IMU's gyro says, by more than one tick a wheel, the
        # tyres' radius difference (three sigma) and 0.1 rad/s of slip allow, does not
        # measure its motion (a stuck encoder at 7.5 m/s turns it by 4.7 rad/s: a replay took
        # one for 20 s and ended 84 m off inside a sigma of 0.6 m; one wheel 10 % low, 9 m).
        track = self.config.vehicle.rear_track_m
        allowed = ((2.0 * self._tick_speed + 3.0 * fp.wheel_lr_std * r
                    * (abs(left) + abs(right))) / track + WHEEL_YAW_SLACK_RAD_S)
        # Only against a fresh gyro sample: over an IMU outage the last one says nothing of a
        # bend the truck entered since (while the outage is bridged on these very samples).
        if (t - self._last_t <= self.config.max_gap_s
                and abs(yaw_rate(left, right, r, track) - self._gz) > allowed):  # NaN: False
            self.counters.wheels_implausible += 1
            return
        if self.filter is None:
            self.initialiser.wheels(t, left, right, left_ticks, right_ticks, modulus)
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
        if not finite(t + ax + ay + az + gx + gy + gz):
            c.imu_nonfinite += 1
            return None
        fp = self.config.filter
        ar, gr = fp.accel_range, fp.gyro_range
        if (abs(ax) > ar or abs(ay) > ar or abs(az) > ar or abs(gx) > gr or abs(gy) > gr
                or abs(gz) > gr):
            c.imu_out_of_range += 1
            return None
        if t <= self._last_t:
            c.imu_backwards += 1
            return None
        dt = t - self._last_t
        if self._k >= 0 and dt > self.config.max_gap_s:
            c.imu_gaps += 1
        self._last_t = t
        self._gz = gz
        self._k += 1
        k = self._k
        f = self.filter
        if f is None:
            init = self.initialiser
            init.imu(t, ax, ay, az, gx, gy, gz)
            if init.aligning and self.state != NavState.LOST:
                self.state = NavState.ALIGNING
            self.horizon.warm(ax, ay, az)
            if not init.ready():
                return None
            self._start(k, t)
            return self._publish(k, t)
        self.predictor.predict(k, t, dt, ax, ay, az, gx, gy, gz, f.bg, f.ba)
        h = self.horizon
        h.add_imu(k, t, ax, ay, az, gx, gy, gz, f.j, self.config.max_gap_s)
        free = self.config.free
        rebase_every = self.config.rebase_every
        max_gap = self.config.max_gap_s
        while h.ready(k, t):
            rk, rt, fx, fy, fz, rgx, rgy, rgz = h.pop()
            if rt - f.tj > max_gap:
                # An outage: the aiding samples inside it carry the state across it, then the
                # sample after it is stepped over its own interval only.
                t_end = rt - self._nominal_dt
                events = []
                while h.has_aiding(t_end):
                    events.append(h.pop_aiding(t_end))
                imu_after, n_after, wheels_after = h.lookahead(self.config.moving_window_s)
                f.bridge(t_end, [] if free else events, imu_after, n_after, wheels_after)
            f.step(rk, rt, fx, fy, fz, rgx, rgy, rgz)
            h.filter_t = rt
            if not free:
                while h.has_aiding(rt):
                    kind, at, a, b = h.pop_aiding(rt)
                    if kind == YAW_GYRO:
                        f.yaw_sample(at, a)
                    else:
                        f.wheel_sample(at, a, b)
                if f.update_due(rt):
                    f.update(rt)
            self._since_rebase += 1
            if f.corrected or self._since_rebase >= rebase_every:
                self._rebase()
        return self._publish(k, t)

    # ------------------------------------------------------------------ internals
    def _start(self, k: int, t: float) -> None:
        s = self.initialiser.start(t)
        self.alignment = s.alignment
        self.start_info = s.info
        self.filter = NavFilter(self.config, self.counters, s.nav, s.ekf, s.gyro_bias_rad_s,
                                s.accel_bias_mps2, s.kvh_bias_rad_s, s.scale, s.kvh_heading_rad,
                                k, t)
        if s.unseen_heading_var_rad2 > 0.0:  # a restored state's, from where it starts
            self.filter.unseen.add(s.unseen_heading_var_rad2, s.nav.lat, s.nav.lon, s.nav.h)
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
        rate = self.config.pose_rate_hz
        if rate > 0.0:
            # The same rule as fusion.replay.on_grid and the daemon's publication grid.
            tick = float(math.floor(t * rate + 1e-6))
            if tick == self._pose_tick:
                self.predictor.track(k)
                return None
            self._pose_tick = tick
        if not self.predictor.publish(k, t):
            # The state is no longer a number: nothing of it can be kept. Start again.
            self.counters.nonfinite_estimates += 1
            self.counters.restarts += 1
            self.nonfinite_t = t
            log.error("the navigation state is not finite at t=%.3f s: navigation starts again",
                      t)
            self.state = NavState.LOST
            self.filter = None
            self.initialiser = Initialiser(self.config)
            self.horizon.restart()
            self.predictor = self._new_predictor()
            return None
        self.counters.published += 1
        state = self.state
        if not self.config.free and state in (NavState.NAVIGATING, NavState.DEGRADED):
            # Degraded while no velocity aiding was fused for a while, while the prediction
            # spans an IMU outage, while the position or the heading is unknown; navigating
            # again once all are over.
            if self.predictor.blind:
                self.degraded_reason = DEGRADED_IMU_OUTAGE
            elif f.tj - f.last_aid_t > self.config.degraded_after_s:
                self.degraded_reason = DEGRADED_NOT_FUSED
            elif self.predictor.horizontal_var > UNKNOWN_POSITION_DEGRADED_M ** 2:
                self.degraded_reason = DEGRADED_POSITION_UNKNOWN
            elif f.unseen.var_rad2 > UNSEEN_HEADING_DEGRADED_RAD ** 2:
                self.degraded_reason = DEGRADED_HEADING_UNSEEN
            else:
                self.degraded_reason = ""
            self.state = NavState.DEGRADED if self.degraded_reason else NavState.NAVIGATING
        return self.predictor.pose
