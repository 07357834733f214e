"""Zero-velocity updates: a truck standing still says more than its wheels.

Stationary (wheel speed and body rate below small thresholds over a whole update window), the
velocity is zero, and (extended mode) the corrected gyros read only the Earth rate seen in the
body, and so does the KVH: the velocity, the gyro biases and the KVH bias are observed
directly. One source, ``zupt``, tested and fused as one.
"""

from __future__ import annotations

import numpy as np

from fusion.earth import earth_rate
from fusion.ekf import BG0, BK, V0, FilterParams

FloatArray = np.ndarray


def measurement(vn: float, ve: float, vd: float, cm: FloatArray, sin_lat: float,
                cos_lat: float, gyro_sum: list[float], kvh_sum: float, kvh_samples: float,
                fp: FilterParams, states: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(z, H, R): the INS velocity (NED) against zero; in the extended mode also the window's
    mean corrected rates against the Earth rate in the body (``gyro_sum``: three sums and
    their count; ``kvh_sum``: the KVH's)."""
    rows = [np.zeros(states) for _ in range(3)]
    for i in range(3):
        rows[i][V0 + i] = 1.0
    zs = [vn, ve, vd]
    rs = [fp.zupt_speed_std ** 2] * 3
    if fp.extended:
        wn, wd = earth_rate(sin_lat, cos_lat)
        eb = cm.T @ np.array((wn, 0.0, wd))
        n = gyro_sum[3]
        if n > 0:
            for i in range(3):
                row = np.zeros(states)
                row[BG0 + i] = -1.0
                rows.append(row)
                zs.append(gyro_sum[i] / n - eb[i])
                rs.append(fp.zupt_rate_std ** 2 / n)
        if kvh_samples > 0:
            row = np.zeros(states)
            row[BK] = -1.0
            rows.append(row)
            zs.append(kvh_sum / kvh_samples - eb[2])
            # The KVH's white noise per sample (its angle random walk at its rate), averaged.
            rs.append(fp.kvh_arw ** 2 * fp.kvh_rate_hz / kvh_samples)
    return np.array(zs), np.vstack(rows), np.diag(rs)
