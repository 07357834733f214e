"""The standard deviations the pose is published with (DESIGN.md 4.4a: a promise).

The published pose is the delayed filter's state carried forward over the horizon by the raw
IMU, so its covariance is the filter's carried forward over the same horizon (the bias
uncertainty in particular grows into velocity and position), plus the running mean square of
the predictor's own difference from the filter once the filter gets there. What a heading no
aid sees adds (:mod:`fusion.unseen_heading`) the predictor adds at each pose.
"""

from __future__ import annotations

import math

import numpy as np

from fusion.ekf import A0

FloatArray = np.ndarray


def published_sigmas(p_horizon: FloatArray, pitch_rad: float, yaw_rad: float,
                     predictor_var: list[float]) -> tuple[float, ...]:
    """North, East, Down (m), vN, vE, vD (m/s), roll, pitch, yaw (rad), one sigma."""
    P = p_horizon
    d = np.sqrt(np.maximum(P.diagonal()[:9], 0.0)).tolist()
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    # Roll and pitch errors from the level components of φ, yaw error -φ_D - tanβ(...).
    a = np.array([[-cy, -sy, 0.0], [sy, -cy, 0.0],
                  [-math.tan(pitch_rad) * cy, -math.tan(pitch_rad) * sy, -1.0]])
    pa = np.dot(np.dot(a, P[A0:A0 + 3, A0:A0 + 3]), a.T)  # np.dot: as fusion.ekf's products
    att = np.sqrt(np.maximum(pa.diagonal(), 0.0)).tolist()
    pv = predictor_var
    return (math.sqrt(d[0] ** 2 + pv[0]), math.sqrt(d[1] ** 2 + pv[1]),
            math.sqrt(d[2] ** 2 + pv[2]), math.sqrt(d[3] ** 2 + pv[3]),
            math.sqrt(d[4] ** 2 + pv[4]), math.sqrt(d[5] ** 2 + pv[5]),
            att[0], att[1], math.sqrt(att[2] ** 2 + pv[6]))
