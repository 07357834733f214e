"""The start of navigation (DESIGN.md 4.2): how the filter gets its first state, from the data.

Three ways in, chosen from what the samples show, never from an assumption they could refute:

- **Stationary** (the paper's case): only samples the wheels and the IMU show to be at rest
  count (:class:`RestDetector`: no encoder tick, and the specific force and rates steady within
  the sensors' noise). Roll and pitch from the mean specific force, gyro biases from the mean
  rate less Earth rate, the KVH bias likewise. Stationary, the accelerometers read the reaction
  to gravity, ``f_b = C_nᵇ (0, 0, -g)``, so ``roll = atan2(-f_y, -f_z)`` and ``pitch =
  atan2(f_x, hypot(f_y, f_z))``; an accelerometer bias shows as a tilt of bias/g (the aided
  filter takes it from there). The alignment lasts ``alignment_duration_s``; motion before it
  is complete starts navigation with what it has, if that is at least ``min_alignment_s``.
- **In motion** (a start or a restart on the road): over ``moving_window_s`` of driving,
  velocity from the wheel speed along the vehicle's x axis, roll and pitch from the specific
  force less the wheel-derived acceleration ``(V̇, V ω_z, -V ω_y)`` (along track, centripetal),
  biases unknown (their datasheet σ), covariances to match; the position is carried over the
  window by dead reckoning. The wheels measure the road contact under the rear axle and the
  IMU sits a lever arm from it: its velocity, its centripetal acceleration and its path over
  the window are the contact's plus the body's rotation about it (in a curve they differ by
  more than the sensors' errors), and roll and pitch, the window's mean, are carried to its
  end at the mean rates.
- **Restored**: a saved state (:mod:`fusion.navstate`) is the prior of either way: a parked
  restart navigates at once from the saved heading; a restart while driving continues from the
  saved position, carried by the encoders' counters over the time the daemon was down.

The initial heading comes from, in order: a ``set_pose``, a restored state, the configuration.
:attr:`Initialiser.info` says which way was taken and how good it was.

Where the configured start pose is where the truck parks (the daemon's ``initial_pose``,
``PipelineConfig.start_pose_in_motion`` false), an in-motion start with no restored state and no
``set_pose`` does not know where the truck is or which way it faces: it starts there all the same
(velocity, attitude, biases and the motion since are as good as ever), with a position sigma of
:data:`UNKNOWN_HORIZONTAL_STD_M` and the heading unknown beside the filter
(:mod:`fusion.unseen_heading`), and the pose stays degraded until a ``set_pose`` gives them.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from fusion.aid_wheels import lever_m
from fusion.dead_reckoning import DeadReckoning
from fusion.earth import OMEGA_IE_RAD_S, earth_rate, gravity, radii
from fusion.ekf import A0, BA0, BG0, BK, EK, P0, SC, V0, ErrorStateEkf
from fusion.navstate import Prior, SavedState
from fusion.odometry import axle_speed, imu_velocity
from fusion.pipeline_config import PipelineConfig
from fusion.rotation import euler_quat, quat_euler, quat_to_dcm, turned_offset
from fusion.strapdown import Strapdown

log = logging.getLogger(__name__)

_DEG = math.pi / 180.0
# An in-motion start that knows neither its position nor its heading: the position's one sigma
# (m), far beyond what the filter's own error reaches, and the heading's variance, uniform
# over the circle (rad²; kept unseen, fusion.unseen_heading).
UNKNOWN_HORIZONTAL_STD_M = 10_000.0
UNKNOWN_VERTICAL_STD_M = 100.0
UNKNOWN_HEADING_VAR_RAD2 = math.pi ** 2 / 3.0
# A horizontal position known no better than this (m, one sigma) is not known: the pose is
# degraded until a set_pose position (fusion.pipeline), and a start says so.
UNKNOWN_POSITION_DEGRADED_M = 1000.0
# A heading no aid sees beyond this (one sigma) leaves the pose degraded until a set_pose:
# 1° turns the track by 1.7 % of the distance driven, more than the filter's own error grows.
UNSEEN_HEADING_DEGRADED_RAD = 1.0 * _DEG
_BLOCK_S = 0.2  # the rest detector's block
_BLOCKS = 5  # blocks it looks at (1 s)


@dataclass(slots=True, frozen=True)
class AlignmentResult:
    """Initial attitude (rad), gyro biases (rad/s) and the spread seen while stationary."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gyro_bias_rad_s: tuple[float, float, float]
    mean_specific_force_mps2: tuple[float, float, float]
    accel_std_mps2: float
    gyro_std_rad_s: float
    samples: int


class Aligner:
    """Accumulates stationary IMU samples (streaming) and solves for the initial attitude."""

    __slots__ = ("_n", "_sf", "_sf2", "_sw", "_sw2")

    def __init__(self) -> None:
        self._n = 0
        self._sf = [0.0, 0.0, 0.0]
        self._sw = [0.0, 0.0, 0.0]
        self._sf2 = 0.0
        self._sw2 = 0.0

    @property
    def samples(self) -> int:
        return self._n

    def add(self, ax: float, ay: float, az: float, gx: float, gy: float, gz: float) -> None:
        self._n += 1
        sf, sw = self._sf, self._sw
        sf[0] += ax
        sf[1] += ay
        sf[2] += az
        sw[0] += gx
        sw[1] += gy
        sw[2] += gz
        self._sf2 += ax * ax + ay * ay + az * az
        self._sw2 += gx * gx + gy * gy + gz * gz

    def merge(self, other: Aligner) -> None:
        self._n += other._n
        for i in range(3):
            self._sf[i] += other._sf[i]
            self._sw[i] += other._sw[i]
        self._sf2 += other._sf2
        self._sw2 += other._sw2

    def mean(self) -> tuple[float, float, float, float, float, float]:
        n = max(self._n, 1)
        sf, sw = self._sf, self._sw
        return sf[0] / n, sf[1] / n, sf[2] / n, sw[0] / n, sw[1] / n, sw[2] / n

    def solve(self, latitude_rad: float, yaw_rad: float) -> AlignmentResult:
        if self._n == 0:
            raise ValueError("alignment needs at least one stationary IMU sample")
        n = self._n
        fx, fy, fz = (s / n for s in self._sf)
        wx, wy, wz = (s / n for s in self._sw)
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.hypot(fy, fz))
        c = quat_to_dcm(*euler_quat(roll, pitch, yaw_rad))
        wie_n, wie_d = earth_rate(math.sin(latitude_rad), math.cos(latitude_rad))
        # Earth rate in the body: C_bⁿᵀ ω_ie (ω_ie has no East component).
        ex = c[0] * wie_n + c[6] * wie_d
        ey = c[1] * wie_n + c[7] * wie_d
        ez = c[2] * wie_n + c[8] * wie_d
        var_f = max(self._sf2 / n - (fx * fx + fy * fy + fz * fz), 0.0) / 3.0
        var_w = max(self._sw2 / n - (wx * wx + wy * wy + wz * wz), 0.0) / 3.0
        return AlignmentResult(roll, pitch, yaw_rad, (wx - ex, wy - ey, wz - ez),
                               (fx, fy, fz), math.sqrt(var_f), math.sqrt(var_w), n)


class _Block:
    """One block of the rest detector: its IMU sums, its KVH sums, its time span, whether a
    wheel ticked in it."""

    __slots__ = ("imu", "kvh_n", "kvh_sum", "moving_samples", "t_end", "t_start")

    def __init__(self, t: float) -> None:
        self.imu = Aligner()
        self.kvh_sum = 0.0
        self.kvh_n = 0
        self.moving_samples = 0
        self.t_start = t
        self.t_end = t


class RestDetector:
    """Whether the truck stands still, from its own data, block by block.

    At rest over the last second: no wheel ticked (a speed under half a tick per wheel sample;
    a block with three such samples moved: one odd sample is an outlier, not a truck creeping,
    which ticks steadily), and the block means of the specific force and the rates spread no
    more than six sigma of what the accelerometers' and gyros' white noise and the installed
    vibration leave in a block mean. Blocks are judged once they are a second old, so the
    onset of motion never enters an alignment.
    """

    def __init__(self, config: PipelineConfig) -> None:
        fp = config.filter
        geo = config.vehicle
        self.block_n = max(1, round(_BLOCK_S * config.imu_rate_hz))
        noise_f = math.sqrt((fp.accel_vrw ** 2 + fp.accel_vibration ** 2) / _BLOCK_S)
        self.f_tol = 6.0 * noise_f
        self.w_tol = 6.0 * fp.gyro_arw / math.sqrt(_BLOCK_S)
        tick_m = 2.0 * math.pi * geo.wheel_radius_m / geo.ticks_per_rev
        self.still_mps = 0.5 * tick_m * fp.wheel_rate_hz
        self.blocks: deque[_Block] = deque()
        self._current: _Block | None = None
        self.wheels_seen = False

    def imu(self, t: float, ax: float, ay: float, az: float, gx: float, gy: float, gz: float
            ) -> _Block | None:
        """Add a sample; the block just completed, if this completed one."""
        b = self._current
        if b is None:
            b = self._current = _Block(t)
        b.imu.add(ax, ay, az, gx, gy, gz)
        b.t_end = t
        if b.imu.samples < self.block_n:
            return None
        self.blocks.append(b)
        if len(self.blocks) > _BLOCKS:
            self.blocks.popleft()
        self._current = None
        return b

    def wheels(self, t: float, speed_mps: float) -> None:
        self.wheels_seen = True
        if abs(speed_mps) > self.still_mps:
            b = self._current if self._current is not None else (
                self.blocks[-1] if self.blocks else None)
            if b is not None:
                b.moving_samples += 1

    def yaw(self, rate: float) -> None:
        b = self._current
        if b is not None:
            b.kvh_sum += rate
            b.kvh_n += 1

    def at_rest(self) -> bool | None:
        """Over the last second: True at rest, False moving, None not known yet (rest takes a
        second to see; wheels that turn say at once that the truck moves)."""
        if any(b.moving_samples >= 3 for b in self.blocks):
            return False
        if len(self.blocks) < _BLOCKS:
            return None
        means = np.array([b.imu.mean() for b in self.blocks])
        spread = means.max(axis=0) - means.min(axis=0)
        return bool(spread[:3].max() <= self.f_tol and spread[3:].max() <= self.w_tol)


@dataclass(slots=True)
class StartInfo:
    """Which way navigation started and how good that was, for the status and the pose."""

    way: str = ""  # stationary | in-motion | restored-parked | restored-moving
    heading_source: str = ""  # set_pose | restored | configuration
    span_s: float = 0.0  # stationary: how long it aligned; in motion: the window
    speed_mps: float = 0.0
    age_s: float | None = None  # restored: how old the saved state was
    t: float = 0.0
    # An in-motion start away from the start pose, without a saved state or a set_pose.
    position_known: bool = True
    heading_known: bool = True
    notes: list[str] = field(default_factory=list)

    def words(self) -> str:
        if self.way == "stationary":
            text = f"stationary over {self.span_s:.1f} s"
        elif self.way == "in-motion":
            text = f"in motion at {self.speed_mps:.1f} m/s"
        elif self.way.startswith("restored"):
            age = "of unknown age" if self.age_s is None else f"{self.age_s:.1f} s old"
            text = f"restored from a state {age} ({self.way.split('-')[1]})"
        else:
            return "not started"
        source = {"set_pose": "a set_pose", "restored": "the saved state"}.get(
            self.heading_source, "the configuration")
        position = "" if self.position_known else ", position unknown"
        heading = f"heading from {source}" if self.heading_known else "heading unknown"
        return f"{text}{position}, {heading}"

    def as_dict(self) -> dict[str, object]:
        return {"way": self.way, "words": self.words(), "heading_source": self.heading_source,
                "span_s": round(self.span_s, 3), "speed_mps": round(self.speed_mps, 3),
                "age_s": None if self.age_s is None else round(self.age_s, 3),
                "t": self.t, "position_known": self.position_known,
                "heading_known": self.heading_known, "notes": list(self.notes)}


@dataclass(slots=True)
class StartState:
    """What navigation starts from: the strapdown state, its covariance, the biases."""

    nav: Strapdown
    ekf: ErrorStateEkf
    gyro_bias_rad_s: list[float]
    accel_bias_mps2: list[float]
    kvh_bias_rad_s: float
    scale: float
    kvh_heading_rad: float
    info: StartInfo
    alignment: AlignmentResult | None = None
    unseen_heading_var_rad2: float = 0.0  # a restored state's (fusion.unseen_heading)


def fit_speed(ts: list[float], vs: list[float]) -> tuple[float, float, float]:
    """Speed at the last time, its slope (m/s²) and the slope's sigma, by least squares."""
    t = np.array(ts)
    v = np.array(vs)
    tc = t - t.mean()
    den = float(tc @ tc)
    slope = float(tc @ (v - v.mean())) / den if den > 0 else 0.0
    resid = v - v.mean() - slope * tc
    sigma = math.sqrt(float(resid @ resid) / max(len(v) - 2, 1) / den) if den > 0 else 1.0
    return float(v.mean()) + slope * float(t[-1] - t.mean()), slope, sigma


def level(fx: float, fy: float, fz: float, wx: float, wy: float, wz: float, speed_mps: float,
          accel_mps2: float, lever: tuple[float, float, float]) -> tuple[float, float]:
    """Roll and pitch of a truck driving along its x axis: gravity in the body is the kinematic
    acceleration less the specific force. The road contact under the rear axle accelerates by
    ``(V̇, V ω_z, -V ω_y)``; the IMU, ``lever`` (forward, right, down) from it, adds its own
    centripetal term ``ω × (ω × r)`` (in a 150 m curve at 15 m/s, 1.2 m ahead of the axle:
    0.012 m/s² along x, more than a tactical accelerometer's bias, 1.2 mrad of pitch if taken
    for gravity). The ``ω̇ × r`` term of a changing turn is left to the window's noise."""
    rx, ry, rz = lever
    # ω × r, then ω × (ω × r)
    ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    cx, cy, cz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
    gx = accel_mps2 + cx - fx
    gy = speed_mps * wz + cy - fy
    gz = -speed_mps * wy + cz - fz
    return math.atan2(gy, gz), math.atan2(-gx, math.hypot(gy, gz))


class _Motion:
    """An in-motion start's window: the IMU means, the wheel speeds against time, the
    displacement so far."""

    def __init__(self, t: float) -> None:
        self.imu = Aligner()
        self.t0 = t
        self.ts: list[float] = []
        self.vs: list[float] = []

    def speed_fit(self) -> tuple[float, float, float]:
        return fit_speed(self.ts, self.vs)


class Initialiser:
    """Before navigation: watches the data and says when and how navigation can start."""

    def __init__(self, config: PipelineConfig, prior: Prior | None = None) -> None:
        self.config = config
        self.detector = RestDetector(config)
        self.aligner = Aligner()
        self._kvh_sum = 0.0
        self._kvh_n = 0
        self._rest_start = math.inf
        # Where navigation starts and which way it faces: the origin and the configured heading
        # unless a set_pose (or a restored state) says otherwise.
        self.position = (config.origin_latitude_deg * _DEG, config.origin_longitude_deg * _DEG,
                         config.origin_height_m)
        self.heading_rad = config.initial_heading_deg * _DEG
        self.heading_source = "configuration"
        self.position_from_set_pose = False
        self.prior = prior
        self._motion: _Motion | None = None
        # Where the truck went since the start pose's moment (the first wheel sample, or a
        # set_pose), in a frame turned by the start heading: an in-motion start begins a while
        # later (the detector, the window).
        self._dr: DeadReckoning | None = None
        self._last_t = -math.inf
        self._last_speed = 0.0
        self._first_ticks: tuple[int, int, int] | None = None
        self._ready: str | None = None
        self.info = StartInfo()
        self.notes: list[str] = []
        if prior is not None:
            s = prior.state
            if prior.state.mode != config.filter.mode:
                self._drop_prior(f"saved in {s.mode} mode, running {config.filter.mode}")

    @property
    def aligning(self) -> bool:
        return self.aligner.samples > 0

    def set_heading(self, heading_rad: float) -> None:
        self.heading_rad = heading_rad
        self.heading_source = "set_pose"
        self._dr = DeadReckoning(self._last_t, 0.0, 0.0) if self._dr is not None else None

    def set_position(self, lat: float, lon: float, h: float) -> None:
        self.position = (lat, lon, h)
        self.position_from_set_pose = True
        self._dr = DeadReckoning(self._last_t, 0.0, 0.0) if self._dr is not None else None

    def _drop_prior(self, why: str) -> None:
        self.notes.append(f"saved state ignored: {why}")
        log.warning("saved navigation state ignored: %s", why)
        self.prior = None

    # ---- samples -----------------------------------------------------------------------------
    def imu(self, t: float, ax: float, ay: float, az: float, gx: float, gy: float, gz: float
            ) -> None:
        self._last_t = t
        det = self.detector
        block = det.imu(t, ax, ay, az, gx, gy, gz)
        m = self._motion
        if m is not None:
            m.imu.add(ax, ay, az, gx, gy, gz)
        if self._dr is not None:
            self._dr.yaw_rate(t, gz)
        if block is None:
            return
        rest = det.at_rest()
        if rest is None:
            return
        if self.prior is not None and self._prior_decision(rest):
            return
        if rest:
            if self._motion is not None:  # stopped during an in-motion window: start over
                self._motion = None
            # The block a second old is known to be at rest: it aligns.
            old = det.blocks[0]
            if self.aligner.samples == 0:
                self._rest_start = old.t_start
            self.aligner.merge(old.imu)
            self._kvh_sum += old.kvh_sum
            self._kvh_n += old.kvh_n
            if old.t_end - self._rest_start >= self.config.alignment_duration_s:
                self._ready = "stationary"
            return
        # Moving.
        span = self.aligner.samples / self.config.imu_rate_hz
        if span >= self.config.min_alignment_s:
            self._ready = "stationary"
            return
        if self.aligner.samples:
            self.notes.append(f"a stationary alignment of {span:.1f} s was cut short")
            self.aligner = Aligner()
            self._kvh_sum, self._kvh_n = 0.0, 0
        if self._motion is None and det.wheels_seen:
            self._motion = _Motion(t)

    def wheels(self, t: float, left: float, right: float, left_ticks: int, right_ticks: int,
               modulus: int) -> None:
        speed = axle_speed(left, right, self.config.vehicle.wheel_radius_m)
        self._last_speed = speed
        if self._dr is None:
            self._dr = DeadReckoning(t, 0.0, 0.0)
        self._dr.speed(t, speed)
        self.detector.wheels(t, speed)
        if self._first_ticks is None and modulus > 0:
            self._first_ticks = (left_ticks, right_ticks, modulus)
        m = self._motion
        if m is not None:
            m.ts.append(t)
            m.vs.append(speed)
            if t - m.t0 >= self.config.moving_window_s and len(m.vs) >= 3:
                self._ready = "in-motion"

    def yaw(self, t: float, rate: float) -> None:
        self.detector.yaw(rate)

    def ready(self) -> bool:
        return self._ready is not None

    # ---- restored -----------------------------------------------------------------------------
    def _prior_decision(self, rest: bool) -> bool:
        """With a saved state: parked (and nothing moved) starts at once from it; moving
        continues from it (an in-motion start with its biases and position). True when the
        decision is made here."""
        prior = self.prior
        assert prior is not None
        s = prior.state
        if rest:
            moved = self._ticks_since(s)
            if moved is None or moved > 0:
                self._drop_prior("the encoders show the truck moved while the daemon was down")
                return False
            # The tilt must still be the saved one: the accelerometers against its gravity.
            det = self.detector
            fx, fy, fz = (float(np.mean([b.imu.mean()[i] for b in det.blocks])) for i in range(3))
            roll, pitch, _ = quat_euler(*s.quaternion)
            tol = 6.0 * math.sqrt(s.covariance[A0][A0] + s.covariance[A0 + 1][A0 + 1]) + 0.01
            if (abs(math.atan2(-fy, -fz) - roll) > tol
                    or abs(math.atan2(fx, math.hypot(fy, fz)) - pitch) > tol):
                self._drop_prior("the tilt is not the saved one")
                return False
            self._ready = "restored-parked"
            return True
        if prior.elapsed_s is None:
            self._drop_prior("saved on another boot and the truck is moving")
            return False
        if self._motion is None and self.detector.wheels_seen:
            self._motion = _Motion(self._last_t)
        return False

    def _ticks_since(self, s: SavedState) -> int | None:
        """Encoder ticks counted between the save and now (None: not known)."""
        if self._first_ticks is None or s.tick_modulus == 0:
            return None
        lt, rt, mod = self._first_ticks
        if mod != s.tick_modulus:
            return None
        return max(abs(_wrap(lt - s.left_ticks, mod)), abs(_wrap(rt - s.right_ticks, mod)))

    # ---- the start -----------------------------------------------------------------------------
    def start(self, t: float) -> StartState:
        way = self._ready
        assert way is not None
        if way == "stationary":
            s = self._start_stationary(t)
        elif way == "in-motion":
            s = self._start_moving(t)
        else:
            s = self._start_parked(t)
        s.info.t = t
        s.info.notes = list(self.notes)
        self.info = s.info
        log.info("navigation starts %s", s.info.words())
        return s

    def _start_stationary(self, t: float) -> StartState:
        cfg = self.config
        fp = cfg.filter
        lat0, lon0, h0 = self.position
        al = self.aligner.solve(lat0, self.heading_rad)
        q = euler_quat(al.roll_rad, al.pitch_rad, al.yaw_rad)
        # Cut short by motion, the truck is already rolling (the detector sees it a second
        # late, and those blocks did not align): the specific force beyond gravity's reaction
        # over them is the velocity gained since it stood.
        moving = self.detector.at_rest() is False
        c = quat_to_dcm(*q)
        dvx = dvy = dvz = 0.0
        v_var = 0.0
        if moving:
            f0 = al.mean_specific_force_mps2
            det = self.detector
            blocks = [*det.blocks, *(() if det._current is None else (det._current,))]
            noise = fp.accel_vrw ** 2 + fp.accel_vibration ** 2
            for b in blocks:
                n = b.imu.samples
                fx, fy, fz = b.imu.mean()[:3]
                span = n / cfg.imu_rate_hz
                dvx += (fx - f0[0]) * span
                dvy += (fy - f0[1]) * span
                dvz += (fz - f0[2]) * span
                v_var += noise * span
            v_var += (fp.accel_bias * len(blocks) * _BLOCK_S) ** 2
        vel = (c[0] * dvx + c[1] * dvy + c[2] * dvz, c[3] * dvx + c[4] * dvy + c[5] * dvz,
               c[6] * dvx + c[7] * dvy + c[8] * dvz)
        nav = Strapdown(q, vel, lat0, lon0, h0)
        # Residual gyro bias: the mean of the alignment span is good to ARW/√T.
        span = max(al.samples / cfg.imu_rate_hz, 1.0)
        bias_std = math.hypot(fp.gyro_arw / math.sqrt(span), 0.1 * fp.gyro_bias)
        tilt_std = max(fp.accel_bias / nav.g, 1e-4)
        ekf = ErrorStateEkf(fp, tilt_std, bias_std,
                            math.sqrt(fp.init_velocity_std ** 2 + v_var) if moving else None)
        if fp.extended:
            _tilt_follows_accel_bias(ekf, nav, al.accel_std_mps2 / math.sqrt(al.samples))
        ez = c[2] * OMEGA_IE_RAD_S * math.cos(lat0) - c[8] * OMEGA_IE_RAD_S * math.sin(lat0)
        kvh_bias = self._kvh_sum / self._kvh_n - ez if self._kvh_n else 0.0
        if self._kvh_n and fp.extended:
            # The mean of the span is good to the KVH's white noise over it.
            ekf.decouple(BK, fp.kvh_arw ** 2 / span + (0.1 * fp.kvh_bias) ** 2)
        info = StartInfo("stationary", self.heading_source, span_s=al.samples / cfg.imu_rate_hz)
        return StartState(nav, ekf, list(al.gyro_bias_rad_s), [0.0, 0.0, 0.0], kvh_bias, 0.0,
                          al.yaw_rad, info, al)

    def _start_moving(self, t: float) -> StartState:
        cfg = self.config
        fp = cfg.filter
        m = self._motion
        assert m is not None
        prior = self.prior
        lat0, lon0, h0 = self.position
        heading0 = self.heading_rad
        gyro_bias = [0.0, 0.0, 0.0]
        accel_bias = [0.0, 0.0, 0.0]
        kvh_bias, scale = 0.0, 0.0
        pos_var = [fp.init_position_std ** 2] * 3
        heading_var = fp.init_heading_std ** 2
        age = None
        way_info = "in-motion"
        if prior is not None:
            carried = self._carry_prior(m)
            if carried is not None:
                (lat0, lon0, h0), heading0, pos_var, heading_var = carried
                s = prior.state
                gyro_bias = list(s.gyro_bias_rad_s)
                accel_bias = list(s.accel_bias_mps2)
                kvh_bias, scale = s.kvh_bias_rad_s, s.odometer_scale
                age = prior.elapsed_s
                way_info = "restored-moving"
        # Levelled with what is known of the biases and the scale (a restored state's).
        fx, fy, fz, wx, wy, wz = m.imu.mean()
        fx, fy, fz = fx - accel_bias[0], fy - accel_bias[1], fz - accel_bias[2]
        wx, wy, wz = wx - gyro_bias[0], wy - gyro_bias[1], wz - gyro_bias[2]
        speed, accel, accel_std = m.speed_fit()
        lever = lever_m(cfg.vehicle)
        roll, pitch = level(fx, fy, fz, wx, wy, wz, speed * (1.0 + scale),
                            accel * (1.0 + scale), lever)
        # That is the attitude of the window's middle (its mean); the start is at its end,
        # half a window later at the mean rates (Euler rates from body rates: on a grade in a
        # curve the yaw rate turns roll and pitch, 0.04 deg over a 0.35 s half window at 15 m/s
        # on 150 m with half a degree of bank).
        half = 0.5 * (t - m.t0)
        sr, cr = math.sin(roll), math.cos(roll)
        roll += (wx + (wy * sr + wz * cr) * math.tan(pitch)) * half
        pitch += (wy * cr - wz * sr) * half
        # Where it went since the start pose's moment, turned by the start heading, at the
        # levelled pitch.
        dr = self._dr
        assert dr is not None
        dr.until(t)
        k = 1.0 + scale
        ch, sh = math.cos(heading0), math.sin(heading0)
        north = (dr.north_m * ch - dr.east_m * sh) * k
        east = (dr.north_m * sh + dr.east_m * ch) * k
        g = gravity(math.sin(lat0), h0)
        rm, rn = radii(math.sin(lat0))
        lat = lat0 + north / (rm + h0)
        lon = lon0 + east / ((rn + h0) * math.cos(lat0))
        h = h0 + dr.distance_m * k * math.sin(pitch)
        yaw = heading0 + dr.turned_rad
        q = euler_quat(roll, pitch, yaw)
        c = quat_to_dcm(*q)
        # The dead reckoning follows the road contact under the rear axle; the start pose is
        # the IMU's, ``lever`` from it: the lever turned with the truck over the window (in a
        # curve, ω_z · window · 1.2 m across the track).
        c0 = quat_to_dcm(*euler_quat(roll, pitch, heading0))
        rx, ry, rz = lever
        dn, de, dd = turned_offset(c0, c, lever)
        lat += dn / (rm + h0)
        lon += de / ((rn + h0) * math.cos(lat0))
        h -= dd
        v = speed * (1.0 + scale)
        # The IMU's velocity: the axle's along x and the body's rotation about the road
        # contact (in a curve, ω_z · 1.2 m sideways), as the wheel aiding models it.
        bx, by, bz = imu_velocity(v, wx, wy, wz, rx, ry, rz)
        vel = (c[0] * bx + c[1] * by + c[2] * bz, c[3] * bx + c[4] * by + c[5] * bz,
               c[6] * bx + c[7] * by + c[8] * bz)
        nav = Strapdown(q, vel, lat, lon, h)
        # Tilt: the accelerometer bias, the fitted acceleration, the window's vibration.
        f_std = max(m.imu.solve(lat, yaw).accel_std_mps2, 1e-3) / math.sqrt(m.imu.samples)
        tilt_std = math.sqrt(fp.accel_bias ** 2 + accel_std ** 2 + f_std ** 2) / g
        # With a scale state, its share of the velocity and the window's displacement is added
        # below as one correlated term; without one, it is independent noise.
        own_scale_std = 0.0 if fp.extended else fp.wheel_scale_std
        v_std = math.hypot(fp.wheel_speed_std / math.sqrt(len(m.vs)), own_scale_std * v)
        heading_var += (fp.gyro_bias * (t - dr.t0)) ** 2
        ekf = ErrorStateEkf(fp, tilt_std, fp.gyro_bias, v_std, math.sqrt(heading_var),
                            math.sqrt(max(pos_var)))
        dr.heading_rad = yaw  # the variance's along/across split at the end heading
        win_var = dr.variance(own_scale_std, math.sqrt(heading_var), tilt_std)
        for i in range(3):
            ekf.decouple(P0 + i, pos_var[i] + win_var[i])
        # The velocity along x is the wheels'; across, the vehicle constraint's.
        cm = np.array(c).reshape(3, 3)
        rb = np.diag([v_std ** 2, fp.nhc_lateral_std ** 2, fp.nhc_vertical_std ** 2])
        ekf.P[V0:V0 + 3, V0:V0 + 3] = cm @ rb @ cm.T
        if fp.extended:
            if prior is not None and way_info == "restored-moving":
                self._prior_bias_covariance(ekf)
            # The levelling took the bias error for tilt as at rest; the speed fit and the
            # window's vibration add their own.
            _tilt_follows_accel_bias(ekf, nav, math.hypot(accel_std, f_std))
            # The start velocity and the window's displacement come from the same wheels as
            # the scale estimate: their errors are the scale's error times the speed and the
            # distance (x = estimate - truth). Independent, the first wheel update would take
            # the agreement of the two for knowledge of the scale (it drew the scale's sigma
            # down by a third within a second while a +0.9 % tyre left 3 sigma).
            j = np.zeros(ekf.n)
            j[P0], j[P0 + 1] = north / k, east / k
            j[P0 + 2] = -dr.distance_m * math.sin(pitch)
            j[V0], j[V0 + 1], j[V0 + 2] = c[0] * speed, c[3] * speed, c[6] * speed
            j[SC] = 1.0
            var_sc = float(ekf.P[SC, SC])
            ekf.P[SC, :] = 0.0
            ekf.P[:, SC] = 0.0
            ekf.P += var_sc * np.outer(j, j)
        source = ("restored" if way_info == "restored-moving"
                  and self.heading_source != "set_pose" else self.heading_source)
        # Away from the start pose (it is where the truck parks) with nothing restored: the
        # truck is somewhere, facing some way; the rest of the state is as good as ever.
        away = way_info == "in-motion" and not cfg.start_pose_in_motion
        if away and not self.position_from_set_pose:
            for i, std in enumerate((UNKNOWN_HORIZONTAL_STD_M, UNKNOWN_HORIZONTAL_STD_M,
                                     UNKNOWN_VERTICAL_STD_M)):
                ekf.decouple(P0 + i, std ** 2)
        unseen = (prior.state.unseen_heading_var_rad2
                  if prior is not None and source == "restored" else 0.0)
        if away and source != "set_pose":
            unseen = UNKNOWN_HEADING_VAR_RAD2
        # What is unknown is said from the state itself: also of a restored one that was.
        info = StartInfo(way_info, source, span_s=t - m.t0, speed_mps=v, age_s=age,
                         position_known=_position_known(ekf),
                         heading_known=unseen <= UNSEEN_HEADING_DEGRADED_RAD ** 2)
        return StartState(nav, ekf, gyro_bias, accel_bias, kvh_bias, scale, yaw, info,
                          unseen_heading_var_rad2=unseen)

    def _carry_prior(self, m: _Motion) -> tuple[tuple[float, float, float], float, list[float],
                                                float] | None:
        """The saved position and heading carried to the start of the window by the ticks
        counted meanwhile (a constant-curvature arc from the saved yaw rate and speed; the
        encoders' differential turn bounds how wrong that can be). None when it cannot be."""
        prior = self.prior
        assert prior is not None and prior.elapsed_s is not None
        s = prior.state
        ticks = self._first_ticks
        geo = self.config.vehicle
        fp = self.config.filter
        if ticks is None or s.tick_modulus != ticks[2] or s.tick_modulus == 0:
            self._drop_prior("no encoder counters to carry it over the restart")
            return None
        mod = s.tick_modulus
        tick_m = 2.0 * math.pi * geo.wheel_radius_m / geo.ticks_per_rev * (1.0 + s.odometer_scale)
        expected = s.speed_mps * prior.elapsed_s / tick_m
        # The counters wrap every ``mod`` ticks: the number of wraps that fits the time gone at
        # the saved speed, if the speed could not have changed that much meanwhile.
        spread = fp.max_accel * prior.elapsed_s ** 2 / 2.0 / tick_m
        if spread > mod / 2:
            self._drop_prior(f"{prior.elapsed_s:.1f} s old while moving: the counters may "
                             "have wrapped")
            return None

        def unwrap(now: int, then: int) -> int:
            d = (now - then) % mod
            return d + mod * round((expected - d) / mod)

        dl, dr_ = unwrap(ticks[0], s.left_ticks), unwrap(ticks[1], s.right_ticks)
        dist = 0.5 * (dl + dr_) * tick_m
        kappa = s.yaw_rate_rad_s / max(s.speed_mps, 0.5)
        turn_arc = kappa * dist
        turn_ticks = (dl - dr_) * tick_m / geo.rear_track_m
        heading0 = quat_euler(*s.quaternion)[2] + turn_arc
        if self.heading_source == "set_pose":
            heading0 = self.heading_rad
        # Chord of the arc from the saved position, at the mean heading.
        psi = quat_euler(*s.quaternion)[2] + 0.5 * turn_arc
        chord = dist if abs(turn_arc) < 1e-9 else 2.0 * math.sin(0.5 * turn_arc) / kappa
        pitch = quat_euler(*s.quaternion)[1]
        north = chord * math.cos(psi) * math.cos(pitch)
        east = chord * math.sin(psi) * math.cos(pitch)
        down = -chord * math.sin(pitch)
        rm, rn = radii(math.sin(s.latitude_rad))
        lat = s.latitude_rad + north / (rm + s.height_m)
        lon = s.longitude_rad + east / ((rn + s.height_m) * math.cos(s.latitude_rad))
        h = s.height_m - down
        # How wrong the arc can be: the differential turn's disagreement with it (plus its
        # own resolution and the tyres' left-right difference).
        turn_var = ((turn_ticks - turn_arc) ** 2 + (tick_m / geo.rear_track_m) ** 2
                    + (fp.wheel_scale_std * dist / geo.rear_track_m) ** 2 * 0.04)
        cov = s.covariance
        heading_var = cov[A0 + 2][A0 + 2] + turn_var
        pos_var = [cov[P0][P0] + (fp.wheel_scale_std * dist) ** 2 + turn_var * dist * dist / 3,
                   cov[P0 + 1][P0 + 1] + (fp.wheel_scale_std * dist) ** 2
                   + turn_var * dist * dist / 3,
                   cov[P0 + 2][P0 + 2] + (cov[A0 + 1][A0 + 1] + 1e-6) * dist * dist]
        if self.position_from_set_pose:
            lat, lon, h = self.position
            pos_var = [fp.init_position_std ** 2] * 3
        return (lat, lon, h), heading0, pos_var, heading_var

    def _prior_bias_covariance(self, ekf: ErrorStateEkf) -> None:
        """The saved biases' and scale's variances, grown by their random walks since."""
        prior = self.prior
        assert prior is not None
        cov = prior.state.covariance
        dt = prior.elapsed_s if prior.elapsed_s is not None else 0.0
        for i in (*range(BG0, BG0 + 3), *range(BA0, BA0 + 3), BK, SC):
            ekf.decouple(i, cov[i][i] + ekf.Q[i] * dt)

    def _start_parked(self, t: float) -> StartState:
        prior = self.prior
        assert prior is not None
        s = prior.state
        fp = self.config.filter
        lat, lon, h = s.latitude_rad, s.longitude_rad, s.height_m
        if self.position_from_set_pose:
            lat, lon, h = self.position
        q = s.quaternion
        heading_source = "restored"
        if self.heading_source == "set_pose":
            roll, pitch, _ = quat_euler(*q)
            q = euler_quat(roll, pitch, self.heading_rad)
            heading_source = "set_pose"
        nav = Strapdown(q, (0.0, 0.0, 0.0), lat, lon, h)
        ekf = ErrorStateEkf(fp, 1e-3, fp.gyro_bias)
        P = np.array(s.covariance)
        # Standing: the velocity is zero to the ZUPT's noise; the rest as saved, the biases
        # grown by their random walk over the time parked.
        P[V0:V0 + 3, :] = 0.0
        P[:, V0:V0 + 3] = 0.0
        for i in range(3):
            P[V0 + i, V0 + i] = fp.init_velocity_std ** 2
        # (Another boot: the time parked is not known on the samples' clock; an hour's worth.)
        dt = prior.elapsed_s if prior.elapsed_s is not None else 3600.0
        P.flat[:: ekf.n + 1] += ekf.Q * min(dt, 3600.0) * np.where(
            np.arange(ekf.n) >= BG0, 1.0, 0.0)
        if heading_source == "set_pose":
            ekf.P = P
            ekf.decouple(A0 + 2, fp.init_heading_std ** 2)
            if fp.extended:
                ekf.decouple(EK, fp.init_heading_std ** 2)
                ekf.P[EK, A0 + 2] = ekf.P[A0 + 2, EK] = -fp.init_heading_std ** 2
        else:
            ekf.P = 0.5 * (P + P.T)
        if self.position_from_set_pose:
            for i in range(3):
                ekf.decouple(P0 + i, fp.init_position_std ** 2)
        unseen = s.unseen_heading_var_rad2 if heading_source == "restored" else 0.0
        info = StartInfo("restored-parked", heading_source, age_s=prior.elapsed_s,
                         position_known=_position_known(ekf),
                         heading_known=unseen <= UNSEEN_HEADING_DEGRADED_RAD ** 2)
        return StartState(nav, ekf, list(s.gyro_bias_rad_s), list(s.accel_bias_mps2),
                          s.kvh_bias_rad_s, s.odometer_scale, quat_euler(*q)[2], info,
                          unseen_heading_var_rad2=unseen)


def _position_known(ekf: ErrorStateEkf) -> bool:
    P = ekf.P
    return bool(P[P0, P0] + P[P0 + 1, P0 + 1] <= UNKNOWN_POSITION_DEGRADED_M ** 2)


def _tilt_follows_accel_bias(ekf: ErrorStateEkf, nav: Strapdown, mean_std_mps2: float) -> None:
    """A levelling takes the accelerometer bias for tilt: the tilt it leaves is the bias
    error's, plus what it measured the specific force to (``mean_std_mps2``, independent: the
    span's noise at rest; the speed fit and the vibration in motion), and the pair makes no
    horizontal acceleration. Independent in the covariance, the first velocity updates
    "learnt" the tilt from that pair (its sigma fell by a third within seconds of driving off
    while the tilt stayed 0.15° off: 98 % of the time inside 3 sigma)."""
    c = nav.dcm()
    wn, wd = earth_rate(math.sin(nav.lat), math.cos(nav.lat))
    ekf.model(0.0, 0.0, -nav.g, c, (wn, 0.0, wd), (wn, 0.0, wd), 0.0)
    F = ekf.F
    # Horizontal δv̇ = F_φ φ_NE + F_b δb = 0 at rest: φ_NE = -F_φ⁻¹ F_b δb.
    f_tilt = F[V0:V0 + 2, A0:A0 + 2]
    f_bias = F[V0:V0 + 2, BA0:BA0 + 3]
    a = -np.linalg.solve(f_tilt, f_bias)
    P = ekf.P
    p_bb = P[BA0:BA0 + 3, BA0:BA0 + 3].copy()
    P[A0:A0 + 2, :] = 0.0
    P[:, A0:A0 + 2] = 0.0
    P[A0:A0 + 2, BA0:BA0 + 3] = a @ p_bb
    P[BA0:BA0 + 3, A0:A0 + 2] = (a @ p_bb).T
    P[A0:A0 + 2, A0:A0 + 2] = a @ p_bb @ a.T + np.eye(2) * (mean_std_mps2 / nav.g) ** 2


def _wrap(d: int, mod: int) -> int:
    d %= mod
    return d - mod if d >= mod // 2 else d
