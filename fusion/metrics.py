"""Accuracy of an estimated trajectory against truth: the paper's figures and a few more.

The estimate is interpolated linearly to the truth times inside the span both cover (yaw is
unwrapped first, so interpolation never crosses the ±180° seam the long way round). Heading
errors are wrapped to [-180, 180). Distance travelled is the horizontal path length of the
truth over that span.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

# Column indices shared by truth.csv and the first ten columns of poses.csv.
T, NORTH, EAST, DOWN, VN, VE, VD, ROLL, PITCH, YAW = range(10)


@dataclass(frozen=True, slots=True)
class Metrics:
    mean_abs_north_m: float
    mean_abs_east_m: float
    mean_abs_down_m: float
    mean_abs_vn_mps: float
    mean_abs_ve_mps: float
    mean_abs_vd_mps: float
    mean_abs_heading_deg: float
    final_horizontal_m: float
    rms_horizontal_m: float
    distance_m: float
    final_percent_of_distance: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def wrap_deg(angle_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrap to [-180, 180)."""
    return np.asarray((angle_deg + 180.0) % 360.0 - 180.0)


def interpolate_to(times: NDArray[np.float64], poses: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """Estimate columns 1..9 at ``times`` (inside the poses' span); yaw unwrapped, then wrapped."""
    out = np.empty((times.size, 10))
    out[:, T] = times
    for col in range(NORTH, YAW + 1):
        values = poses[:, col]
        if col in (ROLL, PITCH, YAW):
            values = np.degrees(np.unwrap(np.radians(values)))
        out[:, col] = np.interp(times, poses[:, T], values)
    for col in (ROLL, PITCH, YAW):
        out[:, col] = wrap_deg(out[:, col])
    return out


def compute_metrics(poses: NDArray[np.float64], truth: NDArray[np.float64]) -> Metrics:
    """``poses``: (n, >=10) in truth-column order; ``truth``: (m, 10). Times must increase."""
    if poses.ndim != 2 or poses.shape[1] < 10 or truth.ndim != 2 or truth.shape[1] < 10:
        raise ValueError("poses and truth need the ten truth columns")
    if poses.shape[0] == 0 or truth.shape[0] == 0:
        raise ValueError(f"no data rows in the {'poses' if poses.shape[0] == 0 else 'truth'}")
    start = max(poses[0, T], truth[0, T])
    end = min(poses[-1, T], truth[-1, T])
    inside = (truth[:, T] >= start) & (truth[:, T] <= end)
    ref = truth[inside]
    if ref.shape[0] < 2:
        raise ValueError(
            f"poses ({poses[0, T]:.3f}..{poses[-1, T]:.3f} s) and truth "
            f"({truth[0, T]:.3f}..{truth[-1, T]:.3f} s) share fewer than two truth samples")
    est = interpolate_to(ref[:, T], poses)
    err = est - ref
    horizontal = np.hypot(err[:, NORTH], err[:, EAST])
    distance = float(np.sum(np.hypot(np.diff(ref[:, NORTH]), np.diff(ref[:, EAST]))))
    final = float(horizontal[-1])
    return Metrics(
        mean_abs_north_m=float(np.mean(np.abs(err[:, NORTH]))),
        mean_abs_east_m=float(np.mean(np.abs(err[:, EAST]))),
        mean_abs_down_m=float(np.mean(np.abs(err[:, DOWN]))),
        mean_abs_vn_mps=float(np.mean(np.abs(err[:, VN]))),
        mean_abs_ve_mps=float(np.mean(np.abs(err[:, VE]))),
        mean_abs_vd_mps=float(np.mean(np.abs(err[:, VD]))),
        mean_abs_heading_deg=float(np.mean(np.abs(wrap_deg(est[:, YAW] - ref[:, YAW])))),
        final_horizontal_m=final,
        rms_horizontal_m=float(np.sqrt(np.mean(horizontal**2))),
        distance_m=distance,
        final_percent_of_distance=100.0 * final / distance if distance > 0 else float("nan"),
    )


def consistency(poses: NDArray[np.float64], truth: NDArray[np.float64]) -> dict[str, float]:
    """Fraction of the truth samples at which the true error lies inside three reported
    standard deviations, per position, velocity and attitude component (poses.csv layout)."""
    start, end = max(poses[0, 0], truth[0, 0]), min(poses[-1, 0], truth[-1, 0])
    ref = truth[(truth[:, 0] >= start) & (truth[:, 0] <= end)]
    est = interpolate_to(ref[:, 0], poses)
    out: dict[str, float] = {}
    for name, col, std_col in (("north", 1, 10), ("east", 2, 11), ("down", 3, 12),
                               ("vn", 4, 13), ("ve", 5, 14), ("vd", 6, 15)):
        std = np.interp(ref[:, 0], poses[:, 0], poses[:, std_col])
        out[name] = float(np.mean(np.abs(est[:, col] - ref[:, col]) <= 3.0 * std))
    for name, col, std_col in (("roll", 7, 16), ("pitch", 8, 17), ("heading", 9, 18)):
        err = (est[:, col] - ref[:, col] + 180.0) % 360.0 - 180.0
        std = np.interp(ref[:, 0], poses[:, 0], poses[:, std_col])
        out[name] = float(np.mean(np.abs(err) <= 3.0 * std))
    return out


def horizontal_errors(poses: NDArray[np.float64], truth: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
    """Horizontal error (m) at each truth time inside the span the poses cover."""
    start, end = max(poses[0, T], truth[0, T]), min(poses[-1, T], truth[-1, T])
    ref = truth[(truth[:, T] >= start) & (truth[:, T] <= end)]
    est = interpolate_to(ref[:, T], poses)
    return np.asarray(np.hypot(est[:, NORTH] - ref[:, NORTH], est[:, EAST] - ref[:, EAST]))
