"""Figures of one replayed run against truth (``aided-ins plot run``), after the paper's
Figs. 6-10: the path, North and East velocity, Down velocity and position, heading and its error.

Truth is drawn red and the aided INS cyan, as in the paper; an optional free-running INS
(``aided-ins replay --free``) is drawn blue.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from fusion.dataset import FloatArray
from fusion.metrics import interpolate_to, wrap_deg

log = logging.getLogger(__name__)

T, N, E, D, VN, VE, VD, ROLL, PITCH, YAW = range(10)


def make_figures(poses: FloatArray, truth: FloatArray, out: Path,
                 free: FloatArray | None = None, label: str = "aided INS") -> list[Path]:
    """Write the PNG files into ``out`` (created) and return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if poses.shape[0] == 0 or truth.shape[0] == 0:
        raise ValueError(f"no data rows in the {'poses' if poses.shape[0] == 0 else 'truth'}")
    out.mkdir(parents=True, exist_ok=True)
    start, end = max(poses[0, T], truth[0, T]), min(poses[-1, T], truth[-1, T])
    ref = truth[(truth[:, T] >= start) & (truth[:, T] <= end)]
    if ref.shape[0] < 2:
        raise ValueError("poses and truth do not overlap in time")
    est = interpolate_to(ref[:, T], poses)
    t = ref[:, T]
    paths: list[Path] = []

    def save(fig: object, name: str) -> None:
        path = out / name
        fig.savefig(path, dpi=110)  # type: ignore[attr-defined]
        plt.close(fig)  # type: ignore[arg-type]
        paths.append(path)

    # Fig. 6/7: path.
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(ref[:, E], ref[:, N], "r-", lw=1.5, label="truth")
    ax.plot(est[:, E], est[:, N], "c-", lw=1.0, label=label)
    if free is not None:
        ax.plot(free[:, E], free[:, N], "b-", lw=0.8, label="free INS")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("Path")
    save(fig, "run_path.png")

    # Fig. 8: North and East velocity.
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for axis, col, name in ((axes[0], VN, "North"), (axes[1], VE, "East")):
        axis.plot(t, ref[:, col], "r-", lw=1.5, label="truth")
        axis.plot(t, est[:, col], "c-", lw=0.8, label=label)
        if free is not None:
            axis.plot(free[:, T], free[:, col], "b-", lw=0.8, label="free INS")
            axis.set_ylim(ref[:, col].min() - 3.0, ref[:, col].max() + 3.0)
        axis.set_ylabel(f"v {name} (m/s)")
        axis.grid(True, alpha=0.3)
    axes[0].legend()
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("North and East velocity")
    save(fig, "run_velocity.png")

    # Fig. 9: Down velocity and position.
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for axis, col, name in ((axes[0], VD, "v Down (m/s)"), (axes[1], D, "Down (m)")):
        axis.plot(t, ref[:, col], "r-", lw=1.5, label="truth")
        axis.plot(t, est[:, col], "c-", lw=0.8, label=label)
        if free is not None:
            axis.plot(free[:, T], free[:, col], "b-", lw=0.8, label="free INS")
            span = ref[:, col].max() - ref[:, col].min()
            axis.set_ylim(ref[:, col].min() - span, ref[:, col].max() + span)
        axis.set_ylabel(name)
        axis.grid(True, alpha=0.3)
    axes[0].legend()
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("Down velocity and position")
    save(fig, "run_down.png")

    # Fig. 10: heading and heading error.
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(t, ref[:, YAW], "r.", ms=1.0, label="truth")
    axes[0].plot(t, est[:, YAW], "c.", ms=0.5, label=label)
    axes[0].set_ylabel("heading (deg)")
    axes[0].legend(markerscale=10)
    err = wrap_deg(est[:, YAW] - ref[:, YAW])
    axes[1].plot(t, err, "c-", lw=0.8)
    if poses.shape[1] >= 19:
        sd = np.interp(t, poses[:, T], poses[:, 18])
        axes[1].plot(t, 3.0 * sd, "k--", lw=0.6, label="±3σ reported")
        axes[1].plot(t, -3.0 * sd, "k--", lw=0.6)
        axes[1].legend()
    axes[1].set_ylabel("heading error (deg)")
    axes[1].set_xlabel("time (s)")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    axes[0].set_title(f"Heading; mean |error| {np.mean(np.abs(err)):.3f} deg")
    save(fig, "run_heading.png")

    # Position and velocity errors with the reported 3σ (consistency at a glance).
    if poses.shape[1] >= 19:
        fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
        for i, (col, std_col, name) in enumerate(((N, 10, "North m"), (E, 11, "East m"),
                                                  (D, 12, "Down m"), (VN, 13, "vN m/s"),
                                                  (VE, 14, "vE m/s"), (VD, 15, "vD m/s"))):
            axis = axes[i % 3, i // 3]
            sd = np.interp(t, poses[:, T], poses[:, std_col])
            axis.plot(t, est[:, col] - ref[:, col], "c-", lw=0.7)
            axis.plot(t, 3.0 * sd, "k--", lw=0.6)
            axis.plot(t, -3.0 * sd, "k--", lw=0.6)
            axis.set_ylabel(f"error {name}")
            axis.grid(True, alpha=0.3)
        axes[2, 0].set_xlabel("time (s)")
        axes[2, 1].set_xlabel("time (s)")
        axes[0, 0].set_title("errors and reported ±3σ")
        save(fig, "run_errors.png")
    log.info("wrote %d figures into %s", len(paths), out)
    return paths
