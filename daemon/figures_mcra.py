"""Figures of the MCRA noise reduction (``aided-ins plot mcra``), after the paper's Figs. 1-2.

- ``mcra_spectrum.png`` (Fig. 1): amplitude spectrum of one accelerometer while the vehicle is
  stationary, the MCRA noise estimate over it and the spectrum after reduction.
- ``mcra_acceleration.png`` (Fig. 2): raw and noise-reduced acceleration over the whole run.
- ``mcra_presence.png``: the signal presence probability p' over time and frequency.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fusion.dataset import Dataset, FloatArray
from fusion.mcra import Mcra, McraParams

log = logging.getLogger(__name__)

AXES = {"x": 0, "y": 1, "z": 2}
_MIN_STATIONARY_S = 30.0


@dataclass(slots=True)
class McraTrace:
    """One MCRA run with its per-frame diagnostics (arrays over frames, bins, channels)."""

    mcra: Mcra
    output: FloatArray  # (n, 3), same length as the input
    power: FloatArray  # (frames, bins, 3) |Y|² of the residual
    noise: FloatArray  # (frames, bins, 3) λ after each frame
    presence: FloatArray  # (frames, bins, 3) p' after each frame


def trace(accel: FloatArray, params: McraParams, rate_hz: float) -> McraTrace:
    """Run MCRA hop by hop over (n, 3) ``accel``, keeping the diagnostics of every frame."""
    mcra = Mcra(params, channels=accel.shape[1], rate_hz=rate_hz)
    power, noise, presence, out = [], [], [], []
    for i in range(0, accel.shape[0], mcra.hop):
        before = mcra.frames
        out.append(mcra.push(accel[i:i + mcra.hop]))
        if mcra.frames > before:
            power.append(mcra.power)
            noise.append(mcra.noise_power)
            presence.append(mcra.presence)
    out.append(mcra.flush())
    empty = np.zeros((0, mcra.bins, accel.shape[1]))
    return McraTrace(mcra, np.concatenate(out),
                     np.array(power) if power else empty,
                     np.array(noise) if noise else empty,
                     np.array(presence) if presence else empty)


def stationary_span(dataset: Dataset) -> tuple[float, float, str]:
    """The stationary span of the run: the alignment span of meta.toml, else the first 60 s."""
    t = dataset.imu[:, 0]
    start, end = dataset.meta.alignment_start_s, dataset.meta.alignment_end_s
    if end - start >= _MIN_STATIONARY_S:
        return start, end, "alignment span of meta.toml"
    return float(t[0]), float(min(t[-1], t[0] + 60.0)), "first 60 s (no alignment span in meta)"


def _amplitude(power: FloatArray, win_sum: float) -> FloatArray:
    """Bin power of a windowed frame to the amplitude of a sinusoid in that bin."""
    return np.sqrt(power) * (2.0 / win_sum)


def _frames_power(x: FloatArray, frame_len: int, hop: int, win: FloatArray) -> FloatArray:
    """Mean |FFT|² over the full frames of the 1-D signal ``x`` (mean removed)."""
    x = x - x.mean()
    starts = range(0, x.size - frame_len + 1, hop)
    frames = np.array([x[s:s + frame_len] * win for s in starts])
    return np.asarray(np.mean(np.abs(np.fft.rfft(frames, axis=1)) ** 2, axis=0))


def make_figures(dataset: Dataset, out_dir: Path, params: McraParams, axis: str = "x"
                 ) -> list[Path]:
    """Write the three PNGs into ``out_dir`` and return their paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    ch = AXES[axis]
    rate = dataset.meta.sensors.imu_rate_hz
    t = dataset.imu[:, 0]
    accel = np.ascontiguousarray(dataset.imu[:, 1:4])
    n = params.frame_len(rate)
    hop = n // 2
    if accel.shape[0] < 2 * n:
        raise ValueError(f"the run has {accel.shape[0]} IMU samples; the figures need at least "
                         f"two frames ({2 * n})")
    paths: list[Path] = []
    run = trace(accel, params, rate)
    mcra = run.mcra
    freqs = mcra.frequencies_hz
    win = np.sqrt(0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n))
    label = f"a{axis}"
    setting = (f"N={n} ({params.frame_s:g} s), M={hop}, δ={params.delta:g}, "
               f"low cut {params.low_cut_hz:g} Hz, floor {params.floor:g}")

    # Fig. 1: the stationary spectrum with the noise estimate over it.
    t0, t1, source = stationary_span(dataset)
    still = (t >= t0) & (t <= t1)
    stat = trace(accel[still], params, rate)
    warm = min(2 * stat.mcra.L, max(stat.noise.shape[0] - 1, 0))
    fig, ax = plt.subplots(figsize=(9, 5))
    if stat.noise.shape[0] > warm:
        raw_p = np.mean(stat.power[warm:, :, ch], axis=0)
        lam = np.mean(stat.noise[warm:, :, ch], axis=0)
        red_p = _frames_power(stat.output[:, ch], n, hop, win)
        wsum = float(win.sum())
        ax.semilogy(freqs, _amplitude(raw_p, wsum), lw=0.8, label=f"raw {label}")
        ax.semilogy(freqs, _amplitude(lam, wsum), lw=1.4, label="MCRA noise estimate √λ")
        ax.semilogy(freqs, _amplitude(red_p, wsum), lw=0.8, alpha=0.8, label="after reduction")
    if params.low_cut_hz > 0:
        ax.axvline(params.low_cut_hz, color="grey", ls=":", label="low-band cut-off")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("amplitude (m/s²)")
    ax.set_title(f"Stationary {label} spectrum, {t0:.0f}-{t1:.0f} s ({source}); "
                 f"mean over frames after 2L")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.text(0.01, 0.01, setting, fontsize=8, color="grey")
    fig.tight_layout()
    paths.append(out_dir / "mcra_spectrum.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Fig. 2: raw and reduced acceleration over the whole run.
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, sharey=True)
    top.plot(t, accel[:, ch], lw=0.4)
    top.set_title(f"raw {label}")
    bottom.plot(t, run.output[:, ch], lw=0.4, color="C1")
    bottom.set_title(f"after MCRA noise reduction (final {mcra.latency_s:.2f} s later)")
    for a in (top, bottom):
        a.set_ylabel("m/s²")
        a.grid(True, alpha=0.3)
    bottom.set_xlabel("time (s)")
    fig.text(0.01, 0.01, setting, fontsize=8, color="grey")
    fig.tight_layout()
    paths.append(out_dir / "mcra_acceleration.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Presence probability over time and frequency.
    fig, ax = plt.subplots(figsize=(10, 5))
    frames = run.presence.shape[0]
    # frame l covers samples [(l-1)M, (l+1)M): its centre is at l·M
    centres = t[0] + np.arange(frames) * hop / rate
    image = ax.pcolormesh(centres, freqs, run.presence[:, :, ch].T, shading="nearest",
                          vmin=0.0, vmax=1.0, cmap="viridis")
    fig.colorbar(image, ax=ax, label="presence probability p'")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(f"MCRA signal presence, {label}")
    fig.text(0.01, 0.01, setting, fontsize=8, color="grey")
    fig.tight_layout()
    paths.append(out_dir / "mcra_presence.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    log.info("wrote %s", ", ".join(str(p) for p in paths))
    return paths
