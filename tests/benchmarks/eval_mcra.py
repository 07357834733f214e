"""MCRA against simple filters on simulated accelerometers, side by side.

Run: ``.venv/bin/python tests/benchmarks/eval_mcra.py [--seeds 0 1 2]``

The simulator (fusion.sim) knows the error-free specific force. The *reference* a noise filter
should reproduce is that plus the accelerometer bias (a bias is not noise: no filter can or
should remove it); the *noise* is the rest (white noise, engine and road vibration,
quantisation). Every filter here is linear once MCRA's gains are fixed, so each output splits
exactly into its effect on the reference and on the noise (MCRA's gains are recorded on the
noisy run and replayed on each part; the script checks that the parts add up). Columns:

- ``NR dB``: noise reduction, 10·log10(Σ noise² / Σ filtered noise²), all three axes;
- ``dist``: RMS distortion of the reference, RMS(F(ref) - ref) in m/s²;
- ``err``: RMS(output - reference) in m/s² (what the INS sees), and ``gain dB`` =
  10·log10(Σ noise² / Σ (output - reference)²);
- ``grav``: |mean(output_z - reference_z)| in m/s² while stationary (alignment span);
- ``latency``: samples (seconds) until an output sample is final.

MCRA N=64 runs with the time constants of the paper (α' = α^(M'/M), L' = L·M/M', the default)
and, for comparison, with the paper's per-frame α and L unchanged ("not rescaled").

Means over seeds; the scenario ``stationary`` is 300 s, ``ntu-loop`` the 5-minute loop,
``straight`` 30 s still, then about two minutes at a constant 15 m/s, then a stop.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from fusion.dataset import FloatArray
from fusion.mcra import Mcra, McraParams, calibrate_delta
from fusion.sim import SimRun, simulate

FS = 200.0


@dataclass(slots=True)
class Filter:
    name: str
    latency_samples: int
    # (noisy, parts) -> (output, filtered parts); parts are linear components of noisy
    run: Callable[[FloatArray, list[FloatArray]], tuple[FloatArray, list[FloatArray]]]


def mcra_filter(name: str, params: McraParams) -> Filter:
    def run(noisy: FloatArray, parts: list[FloatArray]) -> tuple[FloatArray, list[FloatArray]]:
        mcra = Mcra(params, channels=3, rate_hz=FS, keep_gains=True)
        out = mcra.batch(noisy)
        gains = mcra.gain_history
        return out, [Mcra(params, 3, FS, gains=gains).batch(p) for p in parts]
    return Filter(name, params.frame_len(FS) - 1, run)


def butterworth(cut_hz: float, order: int = 4) -> Filter:
    b, a = signal.butter(order, cut_hz, fs=FS)
    zi = signal.lfilter_zi(b, a)

    def lp(x: FloatArray, x0: FloatArray) -> FloatArray:
        y, _ = signal.lfilter(b, a, x, axis=0, zi=zi[:, None] * x0[None, :])
        return np.asarray(y)

    def run(noisy: FloatArray, parts: list[FloatArray]) -> tuple[FloatArray, list[FloatArray]]:
        # steady-state start on the first sample: linear in it, so the parts still add up
        return lp(noisy, noisy[0]), [lp(p, p[0]) for p in parts]
    return Filter(f"Butterworth {order}th {cut_hz:g} Hz", 0, run)


def savgol(window: int, order: int) -> Filter:
    def sg(x: FloatArray) -> FloatArray:
        return np.asarray(signal.savgol_filter(x, window, order, axis=0, mode="interp"))

    def run(noisy: FloatArray, parts: list[FloatArray]) -> tuple[FloatArray, list[FloatArray]]:
        return sg(noisy), [sg(p) for p in parts]
    return Filter(f"Savitzky-Golay {window}/{order}", (window - 1) // 2, run)


def no_filter() -> Filter:
    def run(noisy: FloatArray, parts: list[FloatArray]) -> tuple[FloatArray, list[FloatArray]]:
        return noisy.copy(), [p.copy() for p in parts]
    return Filter("no filter", 0, run)


def split(sim: SimRun) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(noisy, reference, noise, stationary mask) accelerometer arrays of one run."""
    noisy = np.ascontiguousarray(sim.dataset.imu[:, 1:4])
    reference = sim.clean_imu[:, 1:4] + sim.imu_bias[:, 1:4]
    t = sim.dataset.imu[:, 0]
    meta = sim.dataset.meta
    still = (t >= meta.alignment_start_s) & (t <= meta.alignment_end_s)
    if not still.any():
        still = np.ones_like(t, dtype=bool)
    return noisy, reference, noisy - reference, still


def evaluate(filt: Filter, sim: SimRun) -> dict[str, float]:
    noisy, ref, noise, still = split(sim)
    out, (f_ref, f_noise) = filt.run(noisy, [ref, noise])
    mismatch = float(np.max(np.abs(out - f_ref - f_noise)))
    if mismatch > 1e-9:
        raise AssertionError(f"{filt.name}: parts do not add up ({mismatch:.2e})")
    e_noise = float(np.sum(noise ** 2))
    err = out - ref
    return {
        "nr_db": 10 * np.log10(e_noise / np.sum(f_noise ** 2)),
        "dist": float(np.sqrt(np.mean((f_ref - ref) ** 2))),
        "err": float(np.sqrt(np.mean(err ** 2))),
        "gain_db": 10 * np.log10(e_noise / np.sum(err ** 2)),
        "grav": abs(float(np.mean(err[still, 2]))),
        "grav_noisy": abs(float(np.mean(noise[still, 2]))),
    }


def table(title: str, filters: list[Filter], runs: list[SimRun]) -> None:
    print(f"\n{title}  (mean over {len(runs)} seed(s))")
    head = (f"{'filter':<34}{'NR dB':>7}{'dist':>9}{'err':>9}{'gain dB':>9}{'grav':>10}"
            f"{'latency':>16}")
    print(head)
    print("-" * len(head))
    for filt in filters:
        rows = [evaluate(filt, sim) for sim in runs]
        m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        lat = f"{filt.latency_samples} ({filt.latency_samples / FS:.3f} s)"
        print(f"{filt.name:<34}{m['nr_db']:7.1f}{m['dist']:9.4f}{m['err']:9.4f}"
              f"{m['gain_db']:9.1f}{m['grav']:10.1e}{lat:>16}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--sweep", action="store_true",
                        help="also print MCRA variants (cut-off, floor, δ)")
    parser.add_argument("--segments", action="store_true",
                        help="also print MCRA's noise reduction over time on 'straight'")
    args = parser.parse_args()

    paper = McraParams()
    short = McraParams.with_frame(64)
    short_delta = calibrate_delta(short)
    short_cal = replace(short, delta=round(short_delta, 2))
    filters = [
        mcra_filter(f"MCRA paper N=700 δ={paper.delta:g}", paper),
        mcra_filter(f"MCRA N=64 δ={short.delta:g}", short),
        mcra_filter(f"MCRA N=64 δ={short_cal.delta:g} (1 % cal.)", short_cal),
        # the paper's per-frame α and L at N = 64, i.e. time constants 11x shorter
        mcra_filter("MCRA N=64 not rescaled",
                    replace(short, reference_hop_s=short.frame_len(FS) / 2 / FS)),
        butterworth(5.0),
        butterworth(2.0),
        savgol(101, 3),
        savgol(41, 2),
        no_filter(),
    ]
    for scenario in ("stationary", "ntu-loop", "straight"):
        runs = [simulate(scenario, seed, duration_s=300.0 if scenario == "stationary" else None)
                for seed in args.seeds]
        table(scenario, filters, runs)
        if args.sweep:
            variants = [mcra_filter(f"MCRA N=700 cut {c:g} floor {f:g} δ {d:g}",
                                    replace(paper, low_cut_hz=c, floor=f, delta=d))
                        for c, f, d in ((0.5, 0.1, 2.9), (1.0, 0.1, 2.9), (2.0, 0.1, 2.9),
                                        (0.5, 0.3, 2.9), (0.5, 0.03, 2.9), (0.5, 0.1, 5.0),
                                        (0.5, 0.1, 2.0))]
            table(f"{scenario}: MCRA variants", variants, runs)
    if args.segments:
        segments(filters[0], simulate("straight", args.seeds[0]))


def segments(filt: Filter, sim: SimRun, span_s: float = 10.0) -> None:
    """Noise reduction per ``span_s`` window with the speed: how fast MCRA adapts."""
    noisy, ref, noise, _ = split(sim)
    _, (_, f_noise) = filt.run(noisy, [ref, noise])
    t = sim.dataset.imu[:, 0]
    truth = sim.dataset.truth
    speed = np.hypot(truth[:, 4], truth[:, 5]) if truth is not None else np.zeros_like(t)
    print(f"\n{filt.name} on 'straight' seed {sim.dataset.meta.seed}: NR per {span_s:g} s")
    print(f"{'t (s)':>8}{'speed m/s':>11}{'noise RMS':>11}{'NR dB':>8}")
    for start in np.arange(0.0, t[-1], span_s):
        m = (t >= start) & (t < start + span_s)
        nr = 10 * np.log10(np.sum(noise[m] ** 2) / np.sum(f_noise[m] ** 2))
        print(f"{start:8.0f}{np.mean(speed[m]):11.1f}{np.sqrt(np.mean(noise[m] ** 2)):11.4f}"
              f"{nr:8.1f}")


if __name__ == "__main__":
    main()
