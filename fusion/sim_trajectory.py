"""Smooth ground-vehicle trajectories for the simulator, with exact derivatives.

The vehicle's reference point O is the road-surface point under the rear-axle centre. It moves
along the body x axis (rear wheels do not side-slip), so the whole motion follows from four
smooth functions:

- horizontal speed ``v_h(t)`` (a :class:`SmoothSteps` in time; its integral, the horizontal arc
  length ``s(t)``, is analytic),
- curvature ``kappa(s)`` of the plan path (a :class:`SmoothSteps` in arc length; heading
  ``psi(s)`` is its analytic integral),
- road height ``h(s)`` (a Fourier series, periodic over a closed loop), pitch = atan(dh/ds),
- road bank ``roll(s)`` (a Fourier series plus superelevation proportional to curvature).

Every function is C3 (the 7th-order smooth step has zero first to third derivatives at its
ends), so velocity, acceleration, attitude and angular rate are mutually consistent and an
incremental strapdown integrates them to round-off-level truth. :func:`evaluate` returns O's
kinematics in its local NED frame at any array of times.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from fusion.dataset import FloatArray


def _step(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """7th-order smooth step S(u) on [0, 1], its integral from 0 and first two derivatives."""
    u2 = u * u
    u3 = u2 * u
    u4 = u2 * u2
    s = u4 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    integral = u4 * u * (7.0 - 14.0 * u + 10.0 * u2 - 2.5 * u3)
    d1 = 140.0 * u3 * (1.0 - u) ** 3
    d2 = 420.0 * u2 * (1.0 - u) ** 2 * (1.0 - 2.0 * u)
    return s, integral, d1, d2


@dataclass(slots=True)
class SmoothSteps:
    """A function through knots (x_i, y_i), joined by 7th-order smooth steps (C3).

    Outside the knots it continues constant. ``integral`` is measured from ``x[0]``.
    """

    x: FloatArray
    y: FloatArray
    _cum: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.x = np.asarray(self.x, dtype=np.float64)
        self.y = np.asarray(self.y, dtype=np.float64)
        if self.x.ndim != 1 or self.x.shape != self.y.shape or self.x.size < 2:
            raise ValueError("SmoothSteps needs matching 1-D knot arrays of length >= 2")
        if (np.diff(self.x) <= 0).any():
            raise ValueError("SmoothSteps knots must increase")
        # The smooth step averages to 1/2, so each piece integrates to its trapezoid.
        pieces = np.diff(self.x) * (self.y[:-1] + self.y[1:]) / 2.0
        self._cum = np.concatenate([[0.0], np.cumsum(pieces)])

    def evaluate(self, xq: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Value, integral, first, second and third derivative at ``xq``."""
        xq = np.asarray(xq, dtype=np.float64)
        i = np.clip(np.searchsorted(self.x, xq, side="right") - 1, 0, self.x.size - 2)
        x0, width = self.x[i], self.x[i + 1] - self.x[i]
        y0, dy = self.y[i], self.y[i + 1] - self.y[i]
        u = np.clip((xq - x0) / width, 0.0, 1.0)
        s, integral, d1, d2 = _step(u)
        value = y0 + dy * s
        total = self._cum[i] + width * (y0 * u + dy * integral)
        # Constant continuation before the first and after the last knot.
        total = total + np.where(xq < self.x[0], (xq - self.x[0]) * self.y[0], 0.0)
        total = total + np.where(xq > self.x[-1], (xq - self.x[-1]) * self.y[-1], 0.0)
        inside = (xq >= self.x[0]) & (xq <= self.x[-1])
        first = np.where(inside, dy * d1 / width, 0.0)
        second = np.where(inside, dy * d2 / width**2, 0.0)
        d3 = 840.0 * u * (1.0 - u) * (1.0 - 5.0 * u + 5.0 * u * u)
        third = np.where(inside, dy * d3 / width**3, 0.0)
        return value, total, first, second, third


@dataclass(slots=True)
class Fourier:
    """Sum of ``a_m sin(2 pi m x / period + phase_m)``, with derivatives up to the third."""

    period: float
    harmonics: tuple[int, ...] = ()
    amplitudes: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()

    def evaluate(self, xq: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        xq = np.asarray(xq, dtype=np.float64)
        out = [np.zeros_like(xq) for _ in range(4)]
        for m, a, ph in zip(self.harmonics, self.amplitudes, self.phases, strict=True):
            k = 2.0 * np.pi * m / self.period
            arg = k * xq + ph
            sn, cs = np.sin(arg), np.cos(arg)
            out[0] += a * sn
            out[1] += a * k * cs
            out[2] -= a * k * k * sn
            out[3] -= a * k**3 * cs
        return out[0], out[1], out[2], out[3]


@dataclass(slots=True)
class Trajectory:
    """The motion of O: speed in time, curvature, height and bank along the arc length."""

    speed: SmoothSteps  # horizontal speed v_h (m/s) over time (s)
    curvature: SmoothSteps  # plan curvature (1/m, positive turning right) over arc length (m)
    height: Fourier  # road height above the start (m) over arc length
    bank: Fourier  # road bank (rad, positive right side down) over arc length
    heading0_rad: float  # heading at s = 0
    superelevation_m: float = 0.0  # extra bank per unit curvature (rad * m)
    duration_s: float = 0.0
    loop_length_m: float = 0.0


@dataclass(slots=True)
class Kinematics:
    """O's motion at sample times (arrays of shape (n,) or (n, 3)); NED frame at O."""

    t: FloatArray
    s: FloatArray  # horizontal arc length (m)
    speed: FloatArray  # road speed of O along body x (m/s, 3-D)
    height: FloatArray  # height above the start (m)
    vel_n: FloatArray  # (n, 3) velocity of O relative to the Earth, NED
    acc_n: FloatArray  # (n, 3) time derivative of vel_n's NED components
    euler: FloatArray  # (n, 3) roll, pitch, yaw (rad, yaw unwrapped)
    w_nb_b: FloatArray  # (n, 3) body rate relative to the NED frame, body axes
    dw_nb_b: FloatArray  # (n, 3) its time derivative


def evaluate(traj: Trajectory, t: FloatArray) -> Kinematics:
    """O's position-free kinematics at times ``t`` (position is integrated by the caller)."""
    t = np.asarray(t, dtype=np.float64)
    vh, s, dvh, _, _ = traj.speed.evaluate(t)
    kappa, psi_int, dkappa, ddkappa, _ = traj.curvature.evaluate(s)
    psi = traj.heading0_rad + psi_int
    _, h1, h2, h3 = traj.height.evaluate(s)
    h0, _, _, _ = traj.height.evaluate(np.zeros(1))
    height = traj.height.evaluate(s)[0] - h0[0]
    b0, b1, b2, _ = traj.bank.evaluate(s)
    roll = b0 + traj.superelevation_m * kappa
    roll1 = b1 + traj.superelevation_m * dkappa
    roll2 = b2 + traj.superelevation_m * ddkappa
    g = 1.0 + h1 * h1
    pitch = np.arctan(h1)
    pitch1 = h2 / g
    pitch2 = h3 / g - 2.0 * h1 * h2 * h2 / (g * g)

    # Chain rule from arc length to time: x' v and x'' v^2 + x' dv.
    def rates(d1: FloatArray, d2: FloatArray) -> tuple[FloatArray, FloatArray]:
        return d1 * vh, d2 * vh * vh + d1 * dvh

    droll, ddroll = rates(roll1, roll2)
    dpitch, ddpitch = rates(pitch1, pitch2)
    dyaw, ddyaw = rates(kappa, dkappa)

    cp, sp = np.cos(psi), np.sin(psi)
    vel_n = np.stack([vh * cp, vh * sp, -h1 * vh], axis=-1)
    acc_n = np.stack([dvh * cp - vh * sp * dyaw, dvh * sp + vh * cp * dyaw,
                      -(h2 * vh * vh + h1 * dvh)], axis=-1)

    # ZYX Euler rates to body rates, and their derivative.
    cr, sr = np.cos(roll), np.sin(roll)
    cb, sb = np.cos(pitch), np.sin(pitch)
    wx = droll - dyaw * sb
    wy = dpitch * cr + dyaw * cb * sr
    wz = -dpitch * sr + dyaw * cb * cr
    dwx = ddroll - ddyaw * sb - dyaw * cb * dpitch
    dwy = (ddpitch * cr - dpitch * sr * droll + ddyaw * cb * sr
           - dyaw * sb * dpitch * sr + dyaw * cb * cr * droll)
    dwz = (-ddpitch * sr - dpitch * cr * droll + ddyaw * cb * cr
           - dyaw * sb * dpitch * cr - dyaw * cb * sr * droll)
    return Kinematics(
        t=t, s=s, speed=vh * np.sqrt(g), height=height, vel_n=vel_n, acc_n=acc_n,
        euler=np.stack([roll, pitch, psi], axis=-1),
        w_nb_b=np.stack([wx, wy, wz], axis=-1), dw_nb_b=np.stack([dwx, dwy, dwz], axis=-1),
    )


def dcm_from_euler(euler: FloatArray) -> FloatArray:
    """C_b^n (n, 3, 3) from ZYX Euler angles (n, 3) = roll, pitch, yaw (vectorised)."""
    cr, sr = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cp, sp = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    cy, sy = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    c = np.empty((euler.shape[0], 3, 3))
    c[:, 0, 0] = cp * cy
    c[:, 0, 1] = -cr * sy + sr * sp * cy
    c[:, 0, 2] = sr * sy + cr * sp * cy
    c[:, 1, 0] = cp * sy
    c[:, 1, 1] = cr * cy + sr * sp * sy
    c[:, 1, 2] = -sr * cy + cr * sp * sy
    c[:, 2, 0] = -sp
    c[:, 2, 1] = sr * cp
    c[:, 2, 2] = cr * cp
    return c


# --- building scenario paths -------------------------------------------------------------


@dataclass(slots=True, frozen=True)
class Straight:
    length_m: float


@dataclass(slots=True, frozen=True)
class Turn:
    """A turn of ``angle_deg`` (positive right) at ``radius_m``, entered and left through
    smooth-step curvature transitions of ``transition_m`` each (a smoothed clothoid)."""

    angle_deg: float
    radius_m: float
    transition_m: float


Segment = Straight | Turn


def curvature_knots(segments: list[Segment]) -> tuple[FloatArray, FloatArray, list[float]]:
    """Knots of kappa(s) and the arc length at which each segment starts."""
    xs, ys, starts = [0.0], [0.0], []
    s = 0.0
    for seg in segments:
        starts.append(s)
        if isinstance(seg, Straight):
            if seg.length_m <= 0.0:
                raise ValueError(f"straight of non-positive length {seg.length_m}")
            s += seg.length_m
            xs.append(s)
            ys.append(0.0)
        else:
            k = np.sign(seg.angle_deg) / seg.radius_m
            arc = np.radians(abs(seg.angle_deg)) * seg.radius_m - seg.transition_m
            if arc < 0.0:
                raise ValueError(f"turn {seg}: transitions longer than the turn")
            for ds, kk in ((seg.transition_m, k), (arc, k), (seg.transition_m, 0.0)):
                if ds > 0.0:
                    s += ds
                    xs.append(s)
                    ys.append(float(kk))
    starts.append(s)
    return np.array(xs), np.array(ys), starts


def plan_end_point(segments: list[Segment], heading0_rad: float) -> FloatArray:
    """North/east displacement at the end of the path (planar, Gauss-Legendre quadrature)."""
    xs, ys, _ = curvature_knots(segments)
    curve = SmoothSteps(xs, ys)
    nodes, weights = np.polynomial.legendre.leggauss(6)
    total = np.zeros(2)
    for a, b in itertools.pairwise(xs):
        pieces = max(1, int(np.ceil((b - a) / 2.0)))
        edges = np.linspace(a, b, pieces + 1)
        mid = (edges[:-1] + edges[1:]) / 2.0
        half = (edges[1:] - edges[:-1]) / 2.0
        sq = (mid[:, None] + half[:, None] * nodes[None, :]).ravel()
        w = (half[:, None] * weights[None, :]).ravel()
        psi = heading0_rad + curve.evaluate(sq)[1]
        total += [np.sum(w * np.cos(psi)), np.sum(w * np.sin(psi))]
    return total


def close_loop(segments: list[Segment], heading0_rad: float, free: tuple[int, int]
               ) -> list[Segment]:
    """Adjust the lengths of two straights (indices ``free``) so the path ends where it began.

    The end point is linear in straight lengths (their headings are fixed), so one solve is
    exact; the closure is then checked.
    """
    segs = list(segments)
    base = plan_end_point(segs, heading0_rad)
    columns = []
    for i in free:
        bumped = list(segs)
        seg = segs[i]
        assert isinstance(seg, Straight)
        bumped[i] = Straight(seg.length_m + 1.0)
        columns.append(plan_end_point(bumped, heading0_rad) - base)
    delta = np.linalg.solve(np.stack(columns, axis=1), -base)
    for i, d in zip(free, delta, strict=True):
        seg = segs[i]
        assert isinstance(seg, Straight)
        segs[i] = Straight(seg.length_m + float(d))
    miss = plan_end_point(segs, heading0_rad)
    if np.hypot(*miss) > 1e-6:
        raise ValueError(f"loop does not close: misses by {miss}")
    return segs


class SpeedPlan:
    """Builds a speed profile from driving actions, tracking time, arc length and speed."""

    def __init__(self) -> None:
        self.t = [0.0]
        self.v = [0.0]
        self.s = 0.0

    def wait(self, duration_s: float) -> None:
        if self.v[-1] != 0.0:
            raise ValueError("wait needs the vehicle stopped")
        self._knot(duration_s, 0.0)

    def ramp(self, speed_mps: float, duration_s: float) -> None:
        self.s += (self.v[-1] + speed_mps) / 2.0 * duration_s
        self._knot(duration_s, speed_mps)

    def cruise_to(self, s_m: float) -> None:
        """Hold the current speed until arc length ``s_m``."""
        if s_m < self.s - 1e-9 or self.v[-1] <= 0.0:
            raise ValueError(f"cannot cruise from {self.s:.1f} m to {s_m:.1f} m")
        if s_m > self.s:
            self._knot((s_m - self.s) / self.v[-1], self.v[-1])
            self.s = s_m

    def ramp_arriving(self, speed_mps: float, duration_s: float, s_m: float) -> None:
        """Cruise, then ramp so that the ramp ends exactly at arc length ``s_m``."""
        self.cruise_to(s_m - (self.v[-1] + speed_mps) / 2.0 * duration_s)
        self.ramp(speed_mps, duration_s)

    def _knot(self, duration_s: float, speed_mps: float) -> None:
        if duration_s <= 0.0:
            raise ValueError("speed plan steps need a positive duration")
        self.t.append(self.t[-1] + duration_s)
        self.v.append(speed_mps)

    def build(self) -> SmoothSteps:
        return SmoothSteps(np.array(self.t), np.array(self.v))
