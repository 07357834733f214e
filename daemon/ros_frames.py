"""The published pose in ROS frames (REP-103, REP-105), with the bookkeeping that keeps ``odom``
continuous.

Frames:

- ``map``: ENU (x east, y north, z up) about the configured origin; the published pose
  (NED about the same origin) is the pose in ``map``, jumps included.
- ``odom``: continuous. ``map`` -> ``odom`` starts as the identity and takes up every
  *announced* correction of the published pose (a ``set_pose``, a filter reset): the pose after
  one is compared with the pose dead-reckoned from the one before (its velocity and body rate
  over the interval), and the difference is moved into ``map`` -> ``odom``, so ``odom`` ->
  ``base_link`` goes on from where it was, as REP-105 asks.
- ``base_link``: FLU (x forward, y left, z up), at the point the INS navigates (the IMU).
- ``imu_link``: the IMU's own axes (its mounting rotation from the configuration).

What announces a correction is a counter (:attr:`daemon.navcore.NavCore.corrections`): any
jump of the published pose that is counted there lands in ``map`` -> ``odom``, whatever its
cause. Pure functions and one small class; no I/O.

Covariances are put in the frames ROS defines for them: a pose's 6x6 covariance in its parent
frame (position and rotation about the parent's fixed x, y, z axes), a twist's in the child
frame. The estimate carries one-sigma Euler-angle errors (roll, pitch, yaw) taken as
independent; their rotation covariance about the parent's axes is ``J diag(σ²) Jᵀ``, the
columns of ``J`` being the axes each Euler angle turns about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fusion.measurements import Estimate
from fusion.rotation import euler_quat, quat_mul, quat_to_dcm, rotvec_quat

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

# NED -> ENU and FRD -> FLU are both a rotation of pi: about the axis halfway between x and y
# (ENU from NED), about x (FLU from FRD, its own inverse); quaternions (w, x, y, z).
_Q_ENU_FROM_NED = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)
_Q_FRD_FROM_FLU = (0.0, 1.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class FrameNames:
    map: str = "map"
    odom: str = "odom"
    base: str = "base_link"
    imu: str = "imu_link"


@dataclass(frozen=True, slots=True)
class Transform:
    """``parent <- child``: a point ``p`` of the child is ``R p + t`` in the parent; ``R`` the
    unit quaternion (qw, qx, qy, qz), ``t`` in m."""

    tx: float = 0.0
    ty: float = 0.0
    tz: float = 0.0
    qw: float = 1.0
    qx: float = 0.0
    qy: float = 0.0
    qz: float = 0.0

    @property
    def translation(self) -> Vec3:
        return (self.tx, self.ty, self.tz)

    @property
    def rotation(self) -> Mat3:
        return _mat(quat_to_dcm(self.qw, self.qx, self.qy, self.qz))

    def apply(self, p: Vec3) -> Vec3:
        r = self.rotation
        return _add(_mul(r, p), self.translation)

    def then(self, inner: Transform) -> Transform:
        """``self ∘ inner``: ``a <- b`` then ``b <- c`` gives ``a <- c``."""
        qw, qx, qy, qz = quat_mul(self.qw, self.qx, self.qy, self.qz,
                                  inner.qw, inner.qx, inner.qy, inner.qz)
        return _transform(self.apply(inner.translation), (qw, qx, qy, qz))

    def inverse(self) -> Transform:
        q = (self.qw, -self.qx, -self.qy, -self.qz)
        back = Transform(0.0, 0.0, 0.0, *q)
        tx, ty, tz = back.apply(self.translation)
        return Transform(-tx, -ty, -tz, *q)


IDENTITY = Transform()


def _transform(t: Vec3, q: tuple[float, float, float, float]) -> Transform:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0:  # q and -q are the same rotation: keep w >= 0
        n = -n
    return Transform(t[0], t[1], t[2], w / n, x / n, y / n, z / n)


def _mat(c: tuple[float, ...]) -> Mat3:
    return ((c[0], c[1], c[2]), (c[3], c[4], c[5]), (c[6], c[7], c[8]))


def _mul(m: Mat3, v: Vec3) -> Vec3:
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _t(m: Mat3) -> Mat3:
    return ((m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]),
            (m[0][2], m[1][2], m[2][2]))


def _mm(a: Mat3, b: Mat3) -> Mat3:
    # Written out: this runs for every published pose, and generator sums cost ten times more.
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = a
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = b
    return ((a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8),
            (a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8),
            (a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8))


def _madd(a: Mat3, b: Mat3) -> Mat3:
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = a
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = b
    return ((a0 + b0, a1 + b1, a2 + b2), (a3 + b3, a4 + b4, a5 + b5), (a6 + b6, a7 + b7, a8 + b8))


def _diag(a: float, b: float, c: float) -> Mat3:
    return ((a, 0.0, 0.0), (0.0, b, 0.0), (0.0, 0.0, c))


def _skew(v: Vec3) -> Mat3:
    return ((0.0, -v[2], v[1]), (v[2], 0.0, -v[0]), (-v[1], v[0], 0.0))


def similar(r: Mat3, cov: Mat3) -> Mat3:
    """``R Σ Rᵀ``: a covariance re-expressed in the axes ``R`` maps into."""
    return _mm(_mm(r, cov), _t(r))


# ---- the estimate in ROS axes ---------------------------------------------------------------
def map_from_base(est: Estimate) -> Transform:
    """The published pose as ``map <- base_link`` (ENU <- FLU)."""
    q = quat_mul(*quat_mul(*_Q_ENU_FROM_NED, est.qw, est.qx, est.qy, est.qz), *_Q_FRD_FROM_FLU)
    return _transform((est.east_m, est.north_m, -est.down_m), q)


def velocity_enu(est: Estimate) -> Vec3:
    return (est.ve, est.vn, -est.vd)


def rate_flu(est: Estimate) -> Vec3:
    """The body's angular rate (bias-corrected, as the estimate has it) in FLU axes."""
    return (est.rate_x_rad_s, -est.rate_y_rad_s, -est.rate_z_rad_s)


def position_cov_enu(est: Estimate) -> Mat3:
    return _diag(est.std_east_m ** 2, est.std_north_m ** 2, est.std_down_m ** 2)


def velocity_cov_enu(est: Estimate) -> Mat3:
    return _diag(est.std_ve ** 2, est.std_vn ** 2, est.std_vd ** 2)


def rotation_cov_enu(est: Estimate) -> Mat3:
    """Covariance of the attitude error as a small rotation about the fixed ENU axes.

    ZYX Euler angles: yaw turns about the vertical, pitch about the once-yawed y axis, roll
    about the body x axis; in NED these axes are ``z``, ``Rz(γ) y`` and ``Rz(γ) Ry(β) x``.
    """
    cy, sy = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
    cp, sp = math.cos(est.pitch_rad), math.sin(est.pitch_rad)
    # J's columns are those axes in ENU (north and east swapped, down negated): roll
    # (sy cp, cy cp, sp), pitch (cy, -sy, 0), yaw (0, 0, -1). J diag(σ²) Jᵀ, written out.
    vr, vp, vy = est.std_roll_rad ** 2, est.std_pitch_rad ** 2, est.std_yaw_rad ** 2
    r0, r1, r2 = sy * cp, cy * cp, sp
    p0, p1 = cy, -sy
    xx = r0 * vr * r0 + p0 * vp * p0
    xy = r0 * vr * r1 + p0 * vp * p1
    yy = r1 * vr * r1 + p1 * vp * p1
    xz, yz, zz = r0 * vr * r2, r1 * vr * r2, r2 * vr * r2 + vy
    return ((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))


def twist_linear_cov_flu(est: Estimate, c: Mat3 | None = None,
                         rot_cov: Mat3 | None = None) -> Mat3:
    """Covariance of the body-frame velocity ``v_b = Cᵀ v``: the velocity's own, and what the
    attitude error adds (``δv_b = Cᵀ(δv + [v×] δθ)`` to first order). ``c`` (ENU <- FLU) and
    ``rot_cov`` (:func:`rotation_cov_enu`): when the caller has them already."""
    if c is None:
        c = map_from_base(est).rotation
    sk = _skew(velocity_enu(est))
    total = _madd(velocity_cov_enu(est),
                  similar(sk, rot_cov if rot_cov is not None else rotation_cov_enu(est)))
    return similar(_t(c), total)


def imu_mounting(roll_deg: float, pitch_deg: float, yaw_deg: float) -> Transform:
    """``base_link <- imu_link``: the IMU's axes (device -> vehicle FRD by the configured ZYX
    angles) seen from FLU; no offset (``base_link`` is the IMU's point)."""
    r = math.radians
    qm = euler_quat(r(roll_deg), r(pitch_deg), r(yaw_deg))  # FRD <- device
    return _transform((0.0, 0.0, 0.0), quat_mul(*_Q_FRD_FROM_FLU, *qm))  # FLU <- FRD <- device


def dead_reckoned(prev: Estimate, t: float) -> Transform:
    """``map <- base_link`` at ``t`` from ``prev``: its velocity and body rate held."""
    dt = t - prev.t
    base = map_from_base(prev)
    v = velocity_enu(prev)
    w = rate_flu(prev)
    dq = rotvec_quat(w[0] * dt, w[1] * dt, w[2] * dt)
    q = quat_mul(base.qw, base.qx, base.qy, base.qz, *dq)
    return _transform((base.tx + v[0] * dt, base.ty + v[1] * dt, base.tz + v[2] * dt), q)


@dataclass(slots=True)
class FrameKeeper:
    """``map -> odom`` and ``odom -> base_link`` for each published pose (see the module)."""

    map_from_odom: Transform = IDENTITY
    absorbed: int = 0  # corrections moved into map -> odom
    _prev: Estimate | None = None
    _seen: int = 0

    def update(self, est: Estimate, corrections: int, pose: Transform | None = None) -> Transform:
        """``odom <- base_link`` for ``est``; ``corrections``: the announced-correction count
        when ``est`` was made (a change since the last pose says the pose may have jumped);
        ``pose``: ``map_from_base(est)`` when the caller has it already."""
        if pose is None:
            pose = map_from_base(est)
        prev = self._prev
        if corrections != self._seen and prev is not None and est.t >= prev.t:
            # Where the pose would be without the correction, in map; the difference is the
            # correction: pose = jump ∘ expected.
            jump = pose.then(dead_reckoned(prev, est.t).inverse())
            self.map_from_odom = jump.then(self.map_from_odom)
            self.absorbed += 1
        self._seen = corrections
        self._prev = est
        if self.map_from_odom is IDENTITY:  # no correction yet: odom is map
            return pose
        return self.map_from_odom.inverse().then(pose)
