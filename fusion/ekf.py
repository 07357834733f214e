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
vehicle, with the heading error ``-φ_D``. Extended mode adds (Titterton & Weston's psi-angle
model) ``δv̇ = [f_n×] φ - C δb_a - 2[ω_ie×] δv``, ``φ̇ = -[ω_in×] φ + C δb_g``, the gravity
gradient on the vertical channel, and random-walk biases; the KVH heading error grows with its
bias, ``ė_k = -δb_k``, so the yaw observation ``yaw_INS - yaw_KVH = δψ - e_k`` is modelled
instead of being treated as white.

The covariance is propagated at a lower rate than the IMU (the pipeline averages the specific
force over a few IMU intervals), updated in Joseph form and kept symmetric. Measurements can be
χ²-gated: an innovation whose normalised squared length exceeds the gate is rejected whole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fusion.dataset import SensorSpecs

FloatArray = NDArray[np.float64]

P0, V0, A0, BG0, BA0, BK, EK, SC = 0, 3, 6, 9, 12, 15, 16, 17
PAPER_STATES = 9
EXTENDED_STATES = 18

_DEG = math.pi / 180.0
_HOUR = 3600.0


@dataclass(slots=True, frozen=True)
class FilterParams:
    """Noise and initial-uncertainty figures of the filter (SI units, one sigma).

    Continuous-time densities: ``*_rw`` in unit/√s. Built from datasheet specs by
    :meth:`from_specs`; the filter never sees what a simulator drew.
    """

    mode: str = field(default="paper", metadata={"choices": ("paper", "extended")})
    gyro_arw: float = 0.1 * _DEG / 60.0
    accel_vrw: float = 0.03 / 60.0
    gyro_bias: float = 5.0 * _DEG / _HOUR
    accel_bias: float = 0.01
    kvh_arw: float = 0.0667 * _DEG / 60.0
    kvh_bias: float = 1.0 * _DEG / _HOUR
    # In-run bias drift (first-order Gauss-Markov one-sigma and correlation time), modelled
    # as a random walk of density 2σ²/τ; the KVH bias wanders by its spec over ``bias_time_s``.
    gyro_drift: float = 1.0 * _DEG / _HOUR
    gyro_drift_tau_s: float = 300.0
    accel_drift: float = 0.002
    accel_drift_tau_s: float = 300.0
    bias_time_s: float = 3600.0
    # Paper mode has no bias states: the residual biases after alignment are spread into the
    # velocity and attitude process noise over ``paper_bias_time_s``.
    paper_bias_time_s: float = 60.0
    # Tuning (not datasheet): vibration and MCRA's distortion of the specific force act as
    # extra white acceleration noise (m/s²/√Hz); the road-contact constraint is violated by
    # bumps; a little position noise covers the tangent-plane and lever-arm approximations.
    vibration_accel: float = 0.002
    position_rw: float = 0.01
    # Measurement noise of one wheel sample (the pipeline averages several).
    wheel_speed_std: float = 0.05
    lateral_std: float = 0.05
    vertical_std: float = 0.3
    yaw_std: float = 0.2 * _DEG
    kvh_yaw_std: float = 1e-4
    zupt_speed_std: float = 0.005
    zupt_rate_std: float = 4e-4
    wheel_scale_std: float = 0.005
    # Initial uncertainty.
    init_position_std: float = 0.01
    init_velocity_std: float = 0.01
    init_heading_std: float = 0.05 * _DEG
    # χ² gate on the normalised innovation (0: off).
    gate_chi2: float = 0.0

    @property
    def extended(self) -> bool:
        return self.mode == "extended"

    @property
    def states(self) -> int:
        return EXTENDED_STATES if self.extended else PAPER_STATES

    @classmethod
    def from_specs(cls, specs: SensorSpecs, mode: str = "paper", **overrides: float
                   ) -> FilterParams:
        """Datasheet figures (deg/√h, deg/h, m/s/√h, m/s²) -> SI filter parameters."""
        if mode not in ("paper", "extended"):
            raise ValueError(f"mode must be 'paper' or 'extended', got {mode!r}")
        base = cls(
            mode=mode,
            gyro_arw=specs.gyro_arw_deg_sqrt_h * _DEG / 60.0,
            accel_vrw=specs.accel_vrw_mps_sqrt_h / 60.0,
            gyro_bias=specs.gyro_bias_deg_h * _DEG / _HOUR,
            accel_bias=specs.accel_bias_mps2,
            kvh_arw=specs.yaw_gyro_arw_deg_sqrt_h * _DEG / 60.0,
            kvh_bias=specs.yaw_gyro_bias_deg_h * _DEG / _HOUR,
            wheel_scale_std=specs.wheel_radius_rel_std,
            gyro_drift=getattr(specs, "gyro_bias_drift_deg_h", 1.0) * _DEG / _HOUR,
            gyro_drift_tau_s=getattr(specs, "gyro_bias_drift_tau_s", 300.0),
            accel_drift=getattr(specs, "accel_bias_drift_mps2", 0.002),
            accel_drift_tau_s=getattr(specs, "accel_bias_drift_tau_s", 300.0),
            gate_chi2=30.0 if mode == "extended" else 0.0,
        )
        if not overrides:
            return base
        from dataclasses import replace
        return replace(base, **overrides)  # type: ignore[arg-type]


class ErrorStateEkf:
    """Covariance bookkeeping of the error state; the nominal state lives in the strapdown."""

    __slots__ = ("F", "I", "P", "Q", "n", "params")

    def __init__(self, params: FilterParams, tilt_std: float, gyro_bias_std: float) -> None:
        self.params = params
        n = self.n = params.states
        self.I = np.eye(n)
        self.F = np.zeros((n, n))
        p0 = np.zeros(n)
        p0[P0:P0 + 3] = params.init_position_std ** 2
        p0[V0:V0 + 3] = params.init_velocity_std ** 2
        p0[A0:A0 + 2] = tilt_std ** 2
        p0[A0 + 2] = params.init_heading_std ** 2
        q = np.zeros(n)
        q[P0:P0 + 3] = params.position_rw ** 2
        q[V0:V0 + 3] = params.accel_vrw ** 2 + params.vibration_accel ** 2
        q[A0:A0 + 3] = params.gyro_arw ** 2
        if params.extended:
            p0[BG0:BG0 + 3] = gyro_bias_std ** 2
            p0[BA0:BA0 + 3] = params.accel_bias ** 2
            p0[BK] = params.kvh_bias ** 2
            p0[EK] = params.init_heading_std ** 2
            p0[SC] = params.wheel_scale_std ** 2
            q[BG0:BG0 + 3] = 2.0 * params.gyro_drift ** 2 / params.gyro_drift_tau_s
            q[BA0:BA0 + 3] = 2.0 * params.accel_drift ** 2 / params.accel_drift_tau_s
            q[BK] = params.kvh_bias ** 2 / params.bias_time_s
            q[EK] = params.kvh_arw ** 2
        else:
            # Residual biases (the alignment leaves ~gyro_bias_std; the accelerometer bias is
            # folded into the tilt) act as slowly varying errors: spread them as white noise.
            q[V0:V0 + 3] += params.accel_bias ** 2 * params.paper_bias_time_s
            q[A0:A0 + 3] += gyro_bias_std ** 2 * params.paper_bias_time_s
        self.P = np.diag(p0)
        if params.extended:
            # The KVH heading starts from the INS heading: e_k(0) = δψ(0) = -φ_D(0).
            self.P[EK, A0 + 2] = self.P[A0 + 2, EK] = -p0[A0 + 2]
        self.Q = q

    def propagate(self, dt: float, fn: float, fe: float, fd: float,
                  c: tuple[float, ...], w_ie: tuple[float, float, float],
                  w_in: tuple[float, float, float], gravity_gradient: float) -> None:
        """P <- Φ P Φᵀ + Q dt over ``dt`` with the mean NED specific force ``f`` of the interval,
        body->NED DCM ``c`` (9 floats, row-major), Earth rate and ω_in (NED, rad/s)."""
        if dt <= 0.0:
            return
        F = self.F
        F[P0, V0] = F[P0 + 1, V0 + 1] = F[P0 + 2, V0 + 2] = 1.0
        # δv̇ = [f×] φ  (A_n × δΨ of eq. 15)
        F[V0, A0 + 1], F[V0, A0 + 2] = -fd, fe
        F[V0 + 1, A0], F[V0 + 1, A0 + 2] = fd, -fn
        F[V0 + 2, A0], F[V0 + 2, A0 + 1] = -fe, fn
        if self.params.extended:
            wn, we, wd = w_ie
            # -2[ω_ie×] δv and the vertical gravity gradient
            F[V0, V0 + 1], F[V0, V0 + 2] = 2.0 * wd, -2.0 * we
            F[V0 + 1, V0], F[V0 + 1, V0 + 2] = -2.0 * wd, 2.0 * wn
            F[V0 + 2, V0], F[V0 + 2, V0 + 1] = 2.0 * we, -2.0 * wn
            F[V0 + 2, P0 + 2] = gravity_gradient
            # -[ω_in×] φ
            an, ae, ad = w_in
            F[A0, A0 + 1], F[A0, A0 + 2] = ad, -ae
            F[A0 + 1, A0], F[A0 + 1, A0 + 2] = -ad, an
            F[A0 + 2, A0], F[A0 + 2, A0 + 1] = ae, -an
            cm = np.asarray(c).reshape(3, 3)
            F[V0:V0 + 3, BA0:BA0 + 3] = -cm
            F[A0:A0 + 3, BG0:BG0 + 3] = cm
            F[EK, BK] = -1.0
        a = F * dt
        # Eq. 17 keeps the first-order term; the extended mode adds the second (over a 0.1 s
        # step it carries tilt into position).
        phi = self.I + a + 0.5 * (a @ a) if self.params.extended else self.I + a
        P = phi @ self.P @ phi.T
        P.flat[:: self.n + 1] += self.Q * dt  # the diagonal, as a strided view
        self.P = 0.5 * (P + P.T)

    def update(self, z: FloatArray, H: FloatArray, R: FloatArray, gate: float
               ) -> tuple[FloatArray | None, float]:
        """Fuse ``z = H x + ν`` (ν ~ N(0, R)). Returns the error estimate to feed back (None
        when gated) and the normalised innovation squared."""
        P = self.P
        PHt = P @ H.T
        S = H @ PHt + R
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return None, math.inf
        nis = float(z @ Sinv @ z)
        if not math.isfinite(nis) or (gate > 0.0 and nis > gate):
            return None, nis
        K = PHt @ Sinv
        dx = K @ z
        IKH = self.I - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        self.P = 0.5 * (P + P.T)
        return dx, nis

    def horizon(self, dt: float) -> FloatArray:
        """The covariance ``dt`` ahead with the last transition model (not stored)."""
        a = self.F * dt
        phi = self.I + a + 0.5 * (a @ a)
        P = phi @ self.P @ phi.T
        P.flat[:: self.n + 1] += self.Q * dt  # the diagonal, as a strided view
        return P

    def inflate(self, dt: float) -> None:
        """Coast through a gap: grow the covariance as if ``dt`` passed with no dynamics."""
        self.P.flat[:: self.n + 1] += self.Q * dt
