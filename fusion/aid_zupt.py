"""Zero-velocity updates (extended mode): a truck standing still says more than its wheels.

Stationary (wheel speed and body rate below small thresholds over a whole update window), the
velocity is zero, the corrected gyros read only the Earth rate seen in the body, and so does the
KVH: the velocity, the gyro biases and the KVH bias are observed directly.
"""

from __future__ import annotations

import numpy as np

from fusion.earth import earth_rate
from fusion.ekf import BG0, BK, FilterParams

FloatArray = np.ndarray


def velocity(ins_n: float, ins_e: float, ins_d: float, samples: int, fp: FilterParams,
             states: int) -> tuple[list[float], FloatArray, FloatArray]:
    """(z, H, R): the window's mean INS velocity against zero."""
    inv = 1.0 / samples
    h = np.zeros((3, states))
    h[0, 3] = h[1, 4] = h[2, 5] = 1.0
    return [ins_n * inv, ins_e * inv, ins_d * inv], h, np.eye(3) * fp.zupt_speed_std ** 2


def rates(cm: FloatArray, sin_lat: float, cos_lat: float, gyro_sum: list[float],
          kvh_sum: float, kvh_samples: float, fp: FilterParams, states: int
          ) -> tuple[list[np.ndarray], list[float], list[float]]:
    """Rows, innovations and variances of the gyro-bias and KVH-bias observations: the mean
    corrected rates against the Earth rate in the body (``gyro_sum``: three sums and their
    count)."""
    wn, wd = earth_rate(sin_lat, cos_lat)
    eb = cm.T @ np.array((wn, 0.0, wd))
    rows: list[np.ndarray] = []
    zs: list[float] = []
    rs: list[float] = []
    n = gyro_sum[3]
    if n > 0:
        hz = np.zeros((3, states))
        hz[0, BG0] = hz[1, BG0 + 1] = hz[2, BG0 + 2] = -1.0
        rows.append(hz)
        zs.extend([gyro_sum[0] / n - eb[0], gyro_sum[1] / n - eb[1], gyro_sum[2] / n - eb[2]])
        rs.extend([fp.zupt_rate_std ** 2 / n] * 3)
    if kvh_samples > 0:
        hk = np.zeros((1, states))
        hk[0, BK] = -1.0
        rows.append(hk)
        zs.append(kvh_sum / kvh_samples - eb[2])
        rs.append(4.0 * fp.kvh_arw ** 2 * 100.0 / kvh_samples)
    return rows, zs, rs
