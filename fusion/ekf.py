"""One error-state Kalman filter; the paper's 9-state filter and the extended one configured.

Error state (estimate minus truth), in this order:

========  =====  ==============================================================
index     name   meaning
========  =====  ==============================================================
0-2       δp     position error, NED (m)
3-5       δv     velocity error, NED (m/s)
6-8       φ      attitude error, NED rotation vector: C_est = (I - [φ×]) C_true
9-11      δb_g   gyro bias error (rad/s)              extended only
12-14     δb_a   accelerometer bias error (m/s²)      extended only
15        δb_k   KVH (yaw gyro) bias error (rad/s)    extended only
16        e_k    error of the heading integrated from the KVH (rad)  extended only
17        δs     odometer scale-factor error (relative)             extended only
========  =====  ==============================================================

Paper mode (eqs. 12-19): ``δṗ = δv``, ``δv̇ = [A_n×] φ``, ``φ̇ = 0`` with Φ = I + FΔt. The
paper writes Ψ as Euler errors (γ, β, θ); φ is the same thing to first order in a level
vehicle, with the heading error ``-φ_D``. The paper's reduced model has no bias states, so its
process noise must carry what the biases do (``fusion.navfilter``'s budget): the residual
gyro and accelerometer biases as slowly varying noise, and, since nothing ever observes the
position, the error a scale-factor, heading or tilt error of the dead reckoning leaves in it,
which grows with the distance driven, not its square root.

Extended mode adds (Titterton & Weston's psi-angle model) ``δv̇ = [f_n×] φ - C δb_a -
2[ω_ie×] δv``, ``φ̇ = -[ω_in×] φ + C δb_g``, the gravity gradient on the vertical channel, and
random-walk biases; the KVH heading error grows with its bias, ``ė_k = -δb_k``, so the yaw
observation ``yaw_INS - yaw_KVH = δψ - e_k`` is modelled instead of being treated as white.

Every noise figure comes from the datasheet table (``[sensors]``), the vehicle table and the
devices' rates (:meth:`FilterParams.from_specs`), none from a constant here. Measurements are
fused one source at a time (:meth:`ErrorStateEkf.fuse`), each gated on its own normalised
innovation; the covariance update is ``P - K S Kᵀ`` (what Joseph's form gives for the optimal
gain, at half the products; the gain is always the optimal one here), kept symmetric.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from fusion.dataset import DatasetMeta, SensorSpecs, VehicleGeometry

FloatArray = NDArray[np.float64]

P0, V0, A0, BG0, BA0, BK, EK, SC = 0, 3, 6, 9, 12, 15, 16, 17
PAPER_STATES = 9
EXTENDED_STATES = 18

_DEG = math.pi / 180.0
_HOUR = 3600.0

# χ² quantiles at 1 - 1e-4 by degrees of freedom: a consistent source is rejected about once
# in ten thousand updates.
CHI2_GATE = {1: 15.137, 2: 18.421, 3: 21.108, 4: 23.513, 5: 25.745, 6: 27.856, 7: 29.878}


@dataclass(slots=True, frozen=True)
class FilterParams:
    """Noise and initial-uncertainty figures of the filter (SI units, one sigma).

    Continuous-time densities are per √s (``*_arw`` rad/√s, ``accel_vrw`` m/s/√s). Built from
    the datasheet, the vehicle table and the start-pose accuracy by :meth:`from_specs`; the
    filter never sees what a simulator drew.
    """

    mode: str = field(default="paper", metadata={"choices": ("paper", "extended")})
    imu_rate_hz: float = 200.0
    gyro_arw: float = 0.1 * _DEG / 60.0
    accel_vrw: float = 0.03 / 60.0
    gyro_bias: float = 5.0 * _DEG / _HOUR
    accel_bias: float = 0.01
    # In-run bias drift (first-order Gauss-Markov one-sigma and correlation time), modelled
    # as a random walk of density 2σ²/τ.
    gyro_drift: float = 1.0 * _DEG / _HOUR
    gyro_drift_tau_s: float = 300.0
    accel_drift: float = 0.002
    accel_drift_tau_s: float = 300.0
    accel_vibration: float = 0.002
    gyro_vibration: float = 1e-4
    kvh_rate_hz: float = 100.0
    kvh_arw: float = 0.0667 * _DEG / 60.0
    kvh_bias: float = 1.0 * _DEG / _HOUR
    # The KVH bias wanders by its datasheet figure over this long (its random walk).
    kvh_bias_time_s: float = 3600.0
    wheel_rate_hz: float = 100.0
    # One wheel sample's rear-axle speed: the encoders' tick quantisation at the sample rate.
    wheel_speed_std: float = 0.0226
    wheel_scale_std: float = 0.005
    wheel_lr_std: float = 0.001  # the left and right tyres' radius difference (relative)
    nhc_lateral_std: float = 0.05
    nhc_vertical_std: float = 0.3
    # Standing still: what speed hides between two ticks of an update window, and the gyro's
    # white noise per sample.
    zupt_speed_std: float = 0.0032
    zupt_rate_std: float = 4.1e-4
    # A little position noise for the approximations of the dead reckoning (tangent plane,
    # lever arms from nominal geometry), m/√s.
    position_rw: float = 0.01
    init_position_std: float = 0.01
    init_velocity_std: float = 0.01
    init_heading_std: float = 0.05 * _DEG
    # Bound of the odometer scale-factor estimate: a tyre is a few per cent off at most.
    scale_bound: float = 0.05
    max_accel: float = 6.0
    # How fast the road's grade and bank may change under the truck (rad/s, one sigma; a 5 %
    # grade reached in 10 s is 0.29°/s): what an IMU outage leaves of the tilt held across it.
    road_tilt_rate: float = 0.3 * _DEG
    # What a sample beyond is no measurement: the devices' full scales and the top speed.
    gyro_range: float = 90.0 * _DEG
    accel_range: float = 19.6
    kvh_range: float = 375.0 * _DEG
    max_speed: float = 45.0
    gate: bool = True

    @property
    def extended(self) -> bool:
        return self.mode == "extended"

    @property
    def states(self) -> int:
        return EXTENDED_STATES if self.extended else PAPER_STATES

    @classmethod
    def from_specs(cls, specs: SensorSpecs, mode: str = "paper",
                   vehicle: VehicleGeometry | None = None, position_std_m: float = 0.01,
                   heading_std_deg: float = 0.05) -> FilterParams:
        """Datasheet figures (deg/√h, deg/h, m/s/√h, m/s², Hz), the vehicle's geometry and
        how well the start pose is known -> SI filter parameters."""
        if mode not in ("paper", "extended"):
            raise ValueError(f"mode must be 'paper' or 'extended', got {mode!r}")
        geo = vehicle if vehicle is not None else VehicleGeometry()
        # One tick of one wheel, as a speed over one wheel sample; the axle speed averages two
        # wheels, each off by a uniform fraction of a tick.
        tick_m = 2.0 * math.pi * geo.wheel_radius_m / geo.ticks_per_rev
        speed_quantum = tick_m * specs.wheel_rate_hz
        gyro_arw = specs.gyro_arw_deg_sqrt_h * _DEG / 60.0
        return cls(
            mode=mode,
            imu_rate_hz=specs.imu_rate_hz,
            gyro_arw=gyro_arw,
            accel_vrw=specs.accel_vrw_mps_sqrt_h / 60.0,
            gyro_bias=specs.gyro_bias_deg_h * _DEG / _HOUR,
            accel_bias=specs.accel_bias_mps2,
            gyro_drift=specs.gyro_bias_drift_deg_h * _DEG / _HOUR,
            gyro_drift_tau_s=specs.gyro_bias_drift_tau_s,
            accel_drift=specs.accel_bias_drift_mps2,
            accel_drift_tau_s=specs.accel_bias_drift_tau_s,
            accel_vibration=specs.accel_vibration_mps2_sqrt_hz,
            gyro_vibration=specs.gyro_vibration_rad_s_sqrt_hz,
            kvh_rate_hz=specs.yaw_gyro_rate_hz,
            kvh_arw=specs.yaw_gyro_arw_deg_sqrt_h * _DEG / 60.0,
            kvh_bias=specs.yaw_gyro_bias_deg_h * _DEG / _HOUR,
            wheel_rate_hz=specs.wheel_rate_hz,
            wheel_speed_std=speed_quantum / math.sqrt(12.0) / math.sqrt(2.0),
            wheel_scale_std=specs.wheel_radius_rel_std,
            wheel_lr_std=specs.wheel_radius_lr_rel_std,
            nhc_lateral_std=geo.nhc_lateral_std_mps,
            nhc_vertical_std=geo.nhc_vertical_std_mps,
            # An update window (0.1 s) without a tick: under one tick over its length.
            zupt_speed_std=tick_m / 0.1 / math.sqrt(12.0),
            zupt_rate_std=gyro_arw * math.sqrt(specs.imu_rate_hz),
            init_position_std=position_std_m,
            init_heading_std=heading_std_deg * _DEG,
            max_accel=geo.max_accel_mps2,
            gyro_range=specs.gyro_range_deg_s * _DEG,
            accel_range=specs.accel_range_mps2,
            kvh_range=specs.yaw_gyro_range_deg_s * _DEG,
            max_speed=geo.max_speed_mps,
        )

    @classmethod
    def from_meta(cls, meta: DatasetMeta, mode: str = "paper") -> FilterParams:
        return cls.from_specs(meta.sensors, mode, meta.vehicle, meta.initial_position_std_m,
                              meta.initial_heading_std_deg)

    def without_gates(self) -> FilterParams:
        return replace(self, gate=False)


def inverse(S: FloatArray) -> FloatArray | None:
    """S⁻¹ of a square matrix, None if singular. A source measures two or three values (one:
    :meth:`ErrorStateEkf.fuse` divides), and at that size numpy.linalg.inv's checks and its
    LAPACK call cost several times the arithmetic: the closed form (the adjugate over the
    determinant) instead, equal to LAPACK's to rounding."""
    d = S.shape[0]
    if d == 2:
        a, b, c, e = S.ravel().tolist()
        det = a * e - b * c
        if det == 0.0:
            return None
        return np.array([[e / det, -b / det], [-c / det, a / det]])
    if d == 3:
        a, b, c, e, f, g, h, i, j = S.ravel().tolist()
        # Cofactors of the first row give the determinant; the rest the adjugate.
        c00, c01, c02 = f * j - g * i, g * h - e * j, e * i - f * h
        det = a * c00 + b * c01 + c * c02
        if det == 0.0:
            return None
        return np.array([[c00 / det, (c * i - b * j) / det, (b * g - c * f) / det],
                         [c01 / det, (a * j - c * h) / det, (c * e - a * g) / det],
                         [c02 / det, (b * h - a * i) / det, (a * f - b * e) / det]])
    try:
        return np.linalg.inv(S).astype(np.float64, copy=False)
    except np.linalg.LinAlgError:
        return None


def _f_entries(extended: bool) -> list[tuple[int, int]]:
    """The (row, column) of F's state-dependent entries, in the order :meth:`ErrorStateEkf.model`
    writes their values."""
    at = [(V0, A0 + 1), (V0, A0 + 2), (V0 + 1, A0), (V0 + 1, A0 + 2), (V0 + 2, A0),
          (V0 + 2, A0 + 1)]
    if extended:
        at += [(V0, V0 + 1), (V0, V0 + 2), (V0 + 1, V0), (V0 + 1, V0 + 2), (V0 + 2, V0),
               (V0 + 2, V0 + 1), (V0 + 2, P0 + 2), (A0, A0 + 1), (A0, A0 + 2), (A0 + 1, A0),
               (A0 + 1, A0 + 2), (A0 + 2, A0), (A0 + 2, A0 + 1)]
        at += [(V0 + i, BA0 + j) for i in range(3) for j in range(3)]
        at += [(A0 + i, BG0 + j) for i in range(3) for j in range(3)]
    return at


@dataclass(slots=True)
class Fused:
    """One source's test against the filter: innovation, its covariance's diagonal, NIS."""

    accepted: bool
    innovation: list[float]
    innovation_var: list[float]
    nis: float


class ErrorStateEkf:
    """Covariance bookkeeping of the error state; the nominal state lives in the strapdown.

    ``x`` is the error estimate accumulated by the sources of one update (fused one after
    another); the filter feeds it back into the nominal state and zeroes it (:meth:`take`).
    Products are ``np.dot``, not ``@``: the same BLAS call, bit for bit, without the
    generalised-ufunc set-up, which at 18 x 18 and smaller costs as much as the product.
    """

    __slots__ = ("F", "I", "P", "Q", "_F_at", "n", "params", "x")

    def __init__(self, params: FilterParams, tilt_std: float, gyro_bias_std: float,
                 velocity_std: float | None = None, heading_std: float | None = None,
                 position_std: float | None = None) -> None:
        self.params = params
        n = self.n = params.states
        self.I = np.eye(n)
        self.F = np.zeros((n, n))
        F = self.F
        F[P0, V0] = F[P0 + 1, V0 + 1] = F[P0 + 2, V0 + 2] = 1.0  # the constant entries
        if params.extended:
            F[EK, BK] = -1.0
        self._F_at = np.array([r * n + col for r, col in _f_entries(params.extended)],
                              dtype=np.intp)
        self.x = np.zeros(n)
        p0 = np.zeros(n)
        p0[P0:P0 + 3] = (params.init_position_std if position_std is None else position_std) ** 2
        p0[V0:V0 + 3] = (params.init_velocity_std if velocity_std is None else velocity_std) ** 2
        p0[A0:A0 + 2] = tilt_std ** 2
        heading_var = (params.init_heading_std if heading_std is None else heading_std) ** 2
        p0[A0 + 2] = heading_var
        q = np.zeros(n)
        q[P0:P0 + 3] = params.position_rw ** 2
        q[V0:V0 + 3] = params.accel_vrw ** 2 + params.accel_vibration ** 2
        q[A0:A0 + 3] = params.gyro_arw ** 2 + params.gyro_vibration ** 2
        if params.extended:
            p0[BG0:BG0 + 3] = gyro_bias_std ** 2
            p0[BA0:BA0 + 3] = params.accel_bias ** 2
            p0[BK] = params.kvh_bias ** 2
            p0[EK] = heading_var
            p0[SC] = params.wheel_scale_std ** 2
            q[BG0:BG0 + 3] = 2.0 * params.gyro_drift ** 2 / params.gyro_drift_tau_s
            q[BA0:BA0 + 3] = 2.0 * params.accel_drift ** 2 / params.accel_drift_tau_s
            q[BK] = params.kvh_bias ** 2 / params.kvh_bias_time_s
            q[EK] = params.kvh_arw ** 2
        self.P = np.diag(p0)
        if params.extended:
            # The KVH heading starts from the INS heading: e_k(0) = δψ(0) = -φ_D(0).
            self.P[EK, A0 + 2] = self.P[A0 + 2, EK] = -heading_var
        self.Q = q

    def propagate(self, dt: float, fn: float, fe: float, fd: float,
                  c: tuple[float, ...], w_ie: tuple[float, float, float],
                  w_in: tuple[float, float, float], gravity_gradient: float,
                  extra_q: FloatArray | None = None) -> None:
        """P <- Φ P Φᵀ + Q dt over ``dt`` with the mean NED specific force ``f`` of the interval,
        body->NED DCM ``c`` (9 floats, row-major), Earth rate and ω_in (NED, rad/s);
        ``extra_q``: more process noise density on the diagonal (the paper mode's budget)."""
        if dt <= 0.0:
            return
        self.model(fn, fe, fd, c, w_ie, w_in, gravity_gradient)
        F = self.F
        a = F * dt
        # Eq. 17 keeps the first-order term; the extended mode adds the second (over a 0.1 s
        # step it carries tilt into position).
        phi = self.I + a + 0.5 * np.dot(a, a) if self.params.extended else self.I + a
        P = np.dot(np.dot(phi, self.P), phi.T)
        q = self.Q if extra_q is None else self.Q + extra_q
        # The diagonal as a strided view (np.dot's result is C-ordered: reshape is a view).
        P.reshape(-1)[:: self.n + 1] += q * dt
        self.P = 0.5 * (P + P.T)

    def model(self, fn: float, fe: float, fd: float, c: tuple[float, ...],
              w_ie: tuple[float, float, float], w_in: tuple[float, float, float],
              gravity_gradient: float) -> None:
        """The error dynamics F at this state (also what :meth:`horizon` carries P with): the
        entries that depend on it, written in one call at the flat indices ``_F_at`` gives
        (the constant ones are set once, in ``__init__``)."""
        # δv̇ = [f×] φ  (A_n × δΨ of eq. 15)
        values = [-fd, fe, fd, -fn, -fe, fn]
        if self.params.extended:
            wn, we, wd = w_ie
            an, ae, ad = w_in
            # -2[ω_ie×] δv, the vertical gravity gradient, -[ω_in×] φ, the bias couplings
            # -C (velocity, accelerometer) and C (attitude, gyro).
            values += [2.0 * wd, -2.0 * we, -2.0 * wd, 2.0 * wn, 2.0 * we, -2.0 * wn,
                       gravity_gradient, ad, -ae, -ad, an, ae, -an]
            values += [-x for x in c]
            values += c
        np.put(self.F, self._F_at, values)

    def fuse(self, z: FloatArray, H: FloatArray, R: FloatArray, gate: float) -> Fused:
        """Test one source's ``z = H x + ν`` (ν ~ N(0, R)) against the error estimate so far
        and, unless its normalised innovation squared exceeds ``gate`` (0: no gate), fuse it
        (x and P). The test is reported either way."""
        if H.shape[0] == 1:
            return self._fuse_one(float(z[0]), H, float(R[0, 0]), gate)
        P = self.P
        innov = z - np.dot(H, self.x)
        PHt = np.dot(P, H.T)
        S = np.dot(H, PHt) + R
        Sinv = inverse(S)
        if Sinv is None:
            return Fused(False, innov.tolist(), S.diagonal().tolist(), math.inf)
        nis = float(np.dot(np.dot(innov, Sinv), innov))
        result = Fused(False, innov.tolist(), S.diagonal().tolist(), nis)
        if not math.isfinite(nis) or (gate > 0.0 and nis > gate):
            return result
        # P - K S Kᵀ (= P - PHᵀ S⁻¹ HP): the Joseph form's value for the optimal gain, in
        # half its products; symmetrised, as the products' rounding need not be.
        K = np.dot(PHt, Sinv)
        self.x = self.x + np.dot(K, innov)
        P = P - np.dot(K, PHt.T)
        self.P = 0.5 * (P + P.T)
        result.accepted = True
        return result

    def _fuse_one(self, z: float, H: FloatArray, r: float, gate: float) -> Fused:
        """:meth:`fuse` of a single value: the innovation, its variance and the test in
        scalars, and the covariance less one outer product (no inverse; most sources measure
        one value). Equal to the general path to rounding."""
        P = self.P
        h = H[0]
        PHt = np.dot(P, h)
        innov = z - float(np.dot(h, self.x))
        s = float(np.dot(h, PHt)) + r
        if s <= 0.0:
            return Fused(False, [innov], [s], math.inf)
        nis = innov * innov / s
        result = Fused(False, [innov], [s], nis)
        if not math.isfinite(nis) or (gate > 0.0 and nis > gate):
            return result
        self.x = self.x + PHt * (innov / s)
        # P - PHᵀ HP / s as u uᵀ with u = PHᵀ/√s: symmetric to the bit (u_i u_j = u_j u_i).
        u = PHt / math.sqrt(s)
        self.P = P - np.outer(u, u)
        result.accepted = True
        return result

    def take(self) -> FloatArray:
        """The accumulated error estimate, to feed back; the error state is zero again."""
        x, self.x = self.x, np.zeros(self.n)
        return x

    def horizon(self, dt: float) -> FloatArray:
        """The covariance ``dt`` ahead with the last transition model (not stored)."""
        a = self.F * dt
        phi = self.I + a + 0.5 * np.dot(a, a)
        P = np.dot(np.dot(phi, self.P), phi.T)
        P.reshape(-1)[:: self.n + 1] += self.Q * dt  # the diagonal, as in propagate
        return P

    def decouple(self, i: int, var: float) -> None:
        """State ``i`` known afresh to ``var``, uncorrelated with the rest (a reset of it)."""
        self.P[i, :] = 0.0
        self.P[:, i] = 0.0
        self.P[i, i] = var

    def inflate(self, i: int, var: float) -> None:
        """Add ``var`` to the variance of state ``i``."""
        self.P[i, i] += var
