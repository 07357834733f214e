"""The output predictor (DESIGN.md 4.4, PX4 EKF2's pattern): the pose now, at the IMU rate.

The filter runs seconds behind (MCRA's latency); the published pose is its state at ``j``
carried forward to the newest raw sample ``k`` by pre-integrals of the raw IMU (bias-corrected
with the filter's current estimates): rotation ``R_k`` from a fixed frame, velocity and
position sums ``U_k``, ``W_k``, kept in a ring. With ``C_j`` the filter's attitude,

    C_k = C_j R_jᵀ R_k,   v_k = v_j + C_j R_jᵀ (U_k - U_j) + (g - Coriolis) D,

and the same for position (D = t_k - t_j). Every filter correction re-bases the predictor (the
full gain, without re-integrating anything).

The published sigmas (:mod:`fusion.published_sigma`) take the filter's covariance carried over
the horizon, the running mean square of the prediction's difference from the filter once the
filter reaches the same sample, and the tilt/accelerometer-bias ambiguity a turn over the
horizon uncovers.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

from fusion.earth import LocalFrame, earth_rate, transport_rate
from fusion.ekf import BA0, BG0
from fusion.navfilter import NavFilter
from fusion.pose import Pose
from fusion.published_sigma import published_sigmas
from fusion.rotation import (
    quat_mul,
    quat_normalized,
    quat_roll_pitch,
    quat_to_dcm,
    quat_yaw,
    rotvec_quat,
    sculling_dv,
)
from fusion.unseen_heading import UnseenHeading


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


class OutputPredictor:
    """Pre-integrals in a ring, the base from the last re-base, the published pose."""

    def __init__(self, frame: LocalFrame, delay_samples: int, reorder_window_s: float,
                 imu_rate_hz: float, horizon_s: float, predictor_var_gain: float,
                 std_every_s: float, accel_bias_std: float, max_gap_s: float,
                 max_accel_mps2: float, road_tilt_rate_rad_s: float) -> None:
        self.frame = frame
        self.horizon_s = horizon_s
        self.var_gain = predictor_var_gain
        self.std_every_s = std_every_s
        # The ring must hold the filter's lag, delay + reorder window (which the bench scales
        # with its speed), and some: the re-base reads the entry at j.
        self.size = delay_samples + int((2.0 + reorder_window_s) * imu_rate_hz) + 64
        self._ring = [_PreIntegral() for _ in range(self.size)]
        # What was published for each raw index, to compare with the filter once it gets there.
        self._pub_ring = [_Published() for _ in range(self.size)]
        self._base = _Base()
        self.pose = Pose()
        self.published = False  # whether self.pose holds a published pose
        # Running mean square of the prediction's difference from the filter (N, E, D, vN, vE,
        # vD, yaw): the published pose's error is that difference plus the filter's own error.
        self._pred_var = [0.0] * 7
        self._std: tuple[float, ...] = (0.0,) * 9
        # North plus east variance of those (m²): the pipeline's "position unknown" test, a
        # float per pose instead of two reads of the covariance array.
        self.horizontal_var = 0.0
        self._amb = accel_bias_std  # horizontal accelerometer-bias sigma (m/s²)
        self._std_t = -math.inf
        self._std_dirty = True
        # The newest raw sample's rate less the bias estimates (FRD, rad/s), and its sigma.
        self._wx = self._wy = self._wz = 0.0
        self._rate_std = 0.0
        self._unseen = UnseenHeading()  # the filter's, from the first re-base
        self._imu_rate_hz = imu_rate_hz
        # An IMU outage inside the prediction: the raw sample after it carries its rates over
        # the whole outage, which the truck need not have kept. Until the filter (which bridges
        # it with the wheels and the KVH) is past it, the pose is degraded and its sigmas grow
        # by what the vehicle could have done meanwhile (max_accel).
        self._max_gap_s = max_gap_s
        self._max_accel = max_accel_mps2
        self._gap_k = -1
        self._gap_s = 0.0
        self._gap_end_t = 0.0
        # The tilt's variance over the outage (rad²): the roll and pitch rates either side of
        # it and the road's (FilterParams.road_tilt_rate) over its length, and what a
        # levelling in motion leaves (the accelerometer bias over gravity), as the filter's
        # bridge has it when it cannot level.
        self._gap_tilt_var = 0.0
        self._gap_tilt_floor_var = (accel_bias_std / 9.8) ** 2
        self._road_tilt_rate = road_tilt_rate_rad_s
        self._base_j = -1
        self.blind = False
        # What track() found for the sample publish() turns into a pose.
        self._d = self._dn = self._de = self._dd = 0.0
        self._qw, self._qx, self._qy, self._qz = 1.0, 0.0, 0.0, 0.0

    def start(self, k: int, t: float) -> None:
        """Navigation starts at raw sample ``k``: nothing is integrated yet."""
        self._ring[k % self.size].reset(t)

    def predict(self, k: int, t: float, dt: float, ax: float, ay: float, az: float,
                gx: float, gy: float, gz: float, bg: list[float], ba: list[float]) -> None:
        """Integrate raw sample ``k`` into the pre-integrals."""
        tilt_dt = dt
        if dt > self._max_gap_s:
            # The roll and pitch rates of one sample are no guide to the road's grade and bank
            # over an outage (0.04 rad/s into a bend over 3 s: 7° of roll): the tilt is held
            # across it, uncertain by what the rates either side allow (publish).
            tilt_dt = 1.0 / self._imu_rate_hz
            wxy = math.hypot(self._wx, self._wy) + math.hypot(gx - bg[0], gy - bg[1])
            self._gap_k, self._gap_s, self._gap_end_t = k, dt, t
            self._gap_tilt_var = ((wxy * dt) ** 2 + (self._road_tilt_rate * dt) ** 2
                                  + self._gap_tilt_floor_var)
        base = self._base
        ring, size = self._ring, self.size
        p = ring[(k - 1) % size]  # the sample before: the predictor runs on every sample
        qw, qx, qy, qz = p.qw, p.qx, p.qy, p.qz
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_to_dcm(qw, qx, qy, qz)
        # Earth rate is fixed in the pre-integration frame; seen from the body it turns.
        ex, ey, ez = base.ex, base.ey, base.ez
        tx = (gx - bg[0] - (c00 * ex + c10 * ey + c20 * ez)) * tilt_dt
        ty = (gy - bg[1] - (c01 * ex + c11 * ey + c21 * ez)) * tilt_dt
        tz = (gz - bg[2] - (c02 * ex + c12 * ey + c22 * ez)) * dt
        bx, by, bz = sculling_dv(tx, ty, tz, (ax - ba[0]) * dt, (ay - ba[1]) * dt,
                                 (az - ba[2]) * dt)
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
        pw, px, py, pz = rotvec_quat(tx, ty, tz)
        rw, rx, ry, rz = quat_mul(qw, qx, qy, qz, pw, px, py, pz)
        e.qw, e.qx, e.qy, e.qz = quat_normalized(rw, rx, ry, rz)
        e.t = t
        self._wx, self._wy, self._wz = gx - bg[0], gy - bg[1], gz - bg[2]

    def rebase(self, filt: NavFilter) -> None:
        """Take the filter's state at ``j`` as the base."""
        nav = filt.nav
        j = filt.j
        self._base_j = j
        filt.corrected = False
        if filt.jumped:
            # A reset or a set_pose moved the state: what was published before says nothing
            # about the predictor's own error.
            filt.jumped = False
            for pub_entry in self._pub_ring:
                pub_entry.k = -1
        if filt.cov_changed:
            self._std_dirty = True
            filt.cov_changed = False
        ent = self._ring[j % self.size]
        qw, qx, qy, qz = nav.qw, nav.qx, nav.qy, nav.qz
        bw, bx, by, bz = quat_mul(qw, qx, qy, qz, ent.qw, -ent.qx, -ent.qy, -ent.qz)  # C_j R_jᵀ
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = quat_to_dcm(bw, bx, by, bz)
        sl, cl = math.sin(nav.lat), math.cos(nav.lat)
        wn, wd = earth_rate(sl, cl)
        rnh, rmh = nav.rn + nav.h, nav.rm + nav.h
        en, ee, ed = transport_rate(nav.vn, nav.ve, sl, cl, rmh, rnh)
        an, ae, ad = 2.0 * wn + en, ee, 2.0 * wd + ed
        vn, ve, vd = nav.vn, nav.ve, nav.vd
        pn, pe, pd = self.frame.ned(nav.lat, nav.lon, nav.h)
        yaw = quat_yaw(qw, qx, qy, qz)
        pub = self._pub_ring[j % self.size]
        if pub.k == j:
            dyaw = math.remainder(pub.yaw - yaw, 2.0 * math.pi)
            pv = self._pred_var
            a = self.var_gain
            for i, dv in enumerate((pub.n - pn, pub.e - pe, pub.d - pd, pub.vn - nav.vn,
                                    pub.ve - nav.ve, pub.vd - nav.vd, dyaw)):
                e2 = dv * dv
                # Quick to grow (motion starts), slow to forget.
                pv[i] += (a * 10.0 if e2 > pv[i] else a) * (e2 - pv[i])
            self._std_dirty = True
        # The published sigmas change slowly: refresh them at most every ``std_every_s``.
        if self._std_dirty and filt.tj - self._std_t >= self.std_every_s:
            _, pitch, yaw_now = nav.euler()
            self._std = published_sigmas(filt.ekf.horizon(self.horizon_s), pitch, yaw_now,
                                         self._pred_var)
            self.horizontal_var = self._std[0] * self._std[0] + self._std[1] * self._std[1]
            fp = filt.config.filter
            P = filt.ekf.P
            if filt.extended:
                self._amb = math.sqrt(max(P[BA0, BA0], P[BA0 + 1, BA0 + 1], 0.0))
                bias_var = max(P[BG0, BG0], P[BG0 + 1, BG0 + 1], P[BG0 + 2, BG0 + 2], 0.0)
            else:  # no bias states: the datasheet's
                bias_var = fp.gyro_bias * fp.gyro_bias
            self._rate_std = math.sqrt(bias_var + fp.gyro_arw * fp.gyro_arw * self._imu_rate_hz)
            self._std_dirty = False
            self._std_t = filt.tj
        self._unseen = filt.unseen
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

    def track(self, k: int) -> None:
        """The prediction at raw sample ``k`` into the published ring (what a re-base compares
        with the filter once it gets there), without a pose: every sample needs it, only the
        samples on the publication grid need the pose (:meth:`publish`)."""
        b = self._base
        ent = self._ring[k % self.size]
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
        qw, qx, qy, qz = quat_mul(b.bw, b.bx, b.by, b.bz, ent.qw, ent.qx, ent.qy, ent.qz)
        yaw = quat_yaw(qw, qx, qy, qz)  # roll and pitch only for a pose (publish)
        pub = self._pub_ring[k % self.size]
        pub.k, pub.n, pub.e, pub.d, pub.vn, pub.ve, pub.vd, pub.yaw = (
            k, b.pn + dn, b.pe + de, b.pd + dd, ovn, ove, ovd, yaw)
        self._d, self._dn, self._de, self._dd = d, dn, de, dd
        self._qw, self._qx, self._qy, self._qz = qw, qx, qy, qz

    def publish(self, k: int, t: float) -> bool:
        """The pose at raw sample ``k`` into :attr:`pose`; False (and the pose kept) if it is
        not finite."""
        self.track(k)
        b = self._base
        pub = self._pub_ring[k % self.size]
        d, dn, de, dd = self._d, self._dn, self._de, self._dd
        hd2 = 0.5 * d * d
        ovn, ove, ovd, yaw = pub.vn, pub.ve, pub.vd, pub.yaw
        qw, qx, qy, qz = self._qw, self._qx, self._qy, self._qz
        roll, pitch = quat_roll_pitch(qw, qx, qy, qz)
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
        self.blind = self._gap_k > self._base_j
        if self.blind:
            a, gap = self._max_accel, self._gap_s
            since = max(t - self._gap_end_t, 0.0)
            xv = a * gap
            xp = a * gap * (0.5 * gap + since)
            xv2, xp2 = xv * xv, xp * xp
            s0, s1 = math.sqrt(s0 * s0 + xp2), math.sqrt(s1 * s1 + xp2)
            s3, s4 = math.sqrt(s3 * s3 + xv2), math.sqrt(s4 * s4 + xv2)
            s2, s5 = math.sqrt(s[2] * s[2] + xp2), math.sqrt(s[5] * s[5] + xv2)
            speed = max(math.sqrt(ovn * ovn + ove * ove), 1.0)
            s8 = math.sqrt(s[8] * s[8] + min(math.pi, a / speed * gap) ** 2)
            s6 = math.sqrt(s[6] * s[6] + self._gap_tilt_var)
            s7 = math.sqrt(s[7] * s[7] + self._gap_tilt_var)
        else:
            s2, s5, s8 = s[2], s[5], s[8]
            s6, s7 = s[6], s[7]
        lat, lon, height = b.lat + dn / b.rmh, b.lon + de / b.rnh_cos, b.h - dd
        un = self._unseen
        if un.var_rad2 > 0.0:
            # A heading no aid sees turns the published velocity and track with it, at
            # their values now (fusion.unseen_heading).
            var_n, var_e, var_vn, var_ve = un.variances(lat, lon, height, ovn, ove)
            s0, s1 = math.sqrt(s0 * s0 + var_n), math.sqrt(s1 * s1 + var_e)
            s3, s4 = math.sqrt(s3 * s3 + var_vn), math.sqrt(s4 * s4 + var_ve)
            s8 = math.sqrt(s8 * s8 + un.var_rad2)
        n, e, down = pub.n, pub.e, pub.d
        new = Pose()
        new.t, new.north_m, new.east_m, new.down_m = t, n, e, down
        new.vn, new.ve, new.vd = ovn, ove, ovd
        new.roll_rad, new.pitch_rad, new.yaw_rad = roll, pitch, yaw
        new.std_north_m, new.std_east_m, new.std_down_m = s0, s1, s2
        new.std_vn, new.std_ve, new.std_vd = s3, s4, s5
        new.std_roll_rad, new.std_pitch_rad, new.std_yaw_rad = s6, s7, s8
        new.qw, new.qx, new.qy, new.qz = qw, qx, qy, qz
        new.latitude_rad, new.longitude_rad = lat, lon
        new.height_m = height
        new.rate_x_rad_s, new.rate_y_rad_s, new.rate_z_rad_s = self._wx, self._wy, self._wz
        new.std_rate_rad_s = self._rate_std
        if not new.is_finite():
            pub.k = -1  # not what was published
            return False
        self.pose = new
        self.published = True
        return True
