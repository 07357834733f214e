"""Streaming MCRA noise estimation and reduction of accelerometer channels (paper section II).

Minima controlled recursive averaging (Cohen & Berdugo 2002, adopted by Liu et al.): per channel
and frequency bin, the noise power is a recursive average of the noisy power whose smoothing
factor rises towards one when a signal is likely present; presence is decided by the ratio of the
locally smoothed power to its running minimum. The estimated noise amplitude is then subtracted
from each bin (with a spectral floor) and the frames are overlap-added back.

Frames and exactness
    Frames of N samples (``frame_s`` at the IMU rate) with hop M = N/2. Analysis and synthesis
    windows are both sqrt(periodic Hann), whose squares sum to one at 50 % overlap. The output
    is formed as ``y = x - c`` where ``c`` is the overlap-added *removed* part ``(1 - G)·Y``:
    mathematically the same as resynthesising ``G·Y``, but a gain of exactly one gives
    ``c = 0`` and therefore ``y`` bit-identical to ``x``.

Low-band protection
    Gravity and the vehicle's slow specific force are the most stationary part of an accelerometer
    signal, so plain MCRA learns them as noise and subtracts them. A slow causal baseline (2nd-order
    Butterworth low-pass at ``low_cut_hz``, started at steady state on the mean of the first hop)
    is taken out before the STFT, the gain is held at one for bins below ``low_cut_hz``, and
    because ``y = x - c`` the baseline is implicitly added back untouched. ``low_cut_hz = 0``
    disables it.

Deviations from the paper's printed equations (see DESIGN.md 4.1)
    - Smoothing, minima and the presence test work on the *power* |Y|², as in Cohen's MCRA (the
      paper says "amplitude"); δ is therefore a power ratio.
    - Cohen's three-bin frequency smoothing (weights 1/4, 1/2, 1/4) precedes eq. 2.
    - Eq. 10 updates the noise with the noisy power |Y|², not the ratio A_SNR it prints.

Latency and indexing
    Output sample k is input sample k (no phase delay), but it becomes final only when the frame
    ending N-1 samples later has arrived: ``latency_samples = N - 1`` (3.495 s at 700 samples and
    200 Hz). Output is released a hop (M samples) at a time, in order; ``emitted`` counts the
    samples returned so far, so the first row returned by a push is input sample ``emitted``
    (read before the push). ``flush()`` finalises the tail at the end of a recording.

Streaming equals batch
    All numerical work is done per completed hop block, whatever the sizes of the pushes, so any
    chunking gives bit-identical output; ``batch(x)`` is ``push(x)`` followed by ``flush()``.
    The frames completed by one push are transformed together (element-wise operations and
    numpy's row-by-row FFTs give the same bits for one frame or many); only the recursion over
    frames (eqs. 2-11) runs frame by frame. The property test checks the bit identity.

Calibration of δ (``delta``)
    δ is a Neyman-Pearson threshold: it fixes the false-presence rate, the fraction of bin-frames
    with I = 1 on pure white noise (bins at or above the cut-off except Nyquist, after the first
    2L frames). At the paper's settings δ = 2.9 gives 1.04 % (± 0.02 % over seeds;
    ``WHITE_NOISE_FALSE_PRESENCE``); δ = 2.5 gives 3.3 %, 3.0 gives 0.79 %, and Cohen's δ = 5
    gives 0.006 %. A false presence only slows the noise update of that bin for a frame or two;
    a higher δ misses weak signal onsets, which are then learned as noise. The rate depends on the
    frame: at N = 64 with rescaled time constants, α_s' = 0.98 averages many more frames, S/S_min
    is much tighter and δ = 2.9 flags nothing; δ ≈ 1.46 gives 1 % there.
    ``white_noise_false_presence`` measures the rate and ``calibrate_delta`` finds the δ for a
    target rate.

Gain and noise update order
    Frame l is reduced with λ(l), estimated from the frames before it; λ(l+1) is then updated
    with frame l (eqs. 10-11). Using the updated value would let a strong transient remove part
    of itself, because even at p' = 0.9 it enters λ with weight (1 - α̃_d) = 0.005.

Start-up and adaptation (inherent to MCRA; see tests/benchmarks/eval_mcra.py)
    The first frame initialises S, S_min and λ (it is half padding: its power is doubled). A
    stationary noise present from the start is removed at once; bins where that single frame
    happened to be low are flagged present (λ frozen) until the first minimum window has passed
    (at most 2L frames). A noise that rises later (the
    truck drives off and road vibration grows, an engine tone moves with the rpm) looks like a
    signal: it is kept until the minimum search catches up, which takes between L and 2L frames
    (26-52 s at the paper's settings), and λ then converges with α_d (20 frames). Moving tones
    are therefore hardly reduced while driving.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from fusion.iir import butter2_lowpass, filter_rows, steady_state
from fusion.mcra_params import McraParams

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# The rate at which the paper's δ calibration below was measured (fraction of bin-frames).
WHITE_NOISE_FALSE_PRESENCE = 0.0104

_TINY = float(np.finfo(np.float64).tiny)
_MAX_FRAMES = 1024  # frames processed together (bounds the memory of a long batch)


class Mcra:
    """Streaming MCRA over ``channels`` columns sampled at ``rate_hz``.

    ``push(x)`` takes an (n, channels) array (n may be 0, 1 or thousands) and returns the
    (m, channels) samples that became final, in input order (m is a multiple of the hop M);
    ``push_sample(values)`` is the cheap path for one sample. Pushes that complete no hop only
    copy into a preallocated block and return an empty (read-only) array. The first row of a
    push's result is input sample ``emitted`` (as read before the push); a sample is returned
    at the latest by the push of the sample ``latency_samples`` = N - 1 after it.
    ``gains`` is a diagnostic: None estimates the gains (normal use); a number holds the gain of
    every bin above the cut-off at that value (1.0 reproduces the input exactly); an array of
    shape (frames, bins, channels) replays gains recorded from ``gain`` of an earlier run, which
    splits a run into its (linear) effect on the clean signal and on the noise; ``keep_gains``
    records them (``gain_history``).
    """

    def __init__(self, params: McraParams | None = None, channels: int = 3,
                 rate_hz: float = 200.0, *, names: Sequence[str] | None = None,
                 gains: float | FloatArray | None = None, keep_gains: bool = False) -> None:
        self.params = params if params is not None else McraParams()
        if channels < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        p = self.params
        if p.low_cut_hz >= rate_hz / 2:
            raise ValueError(f"low_cut_hz {p.low_cut_hz} must be below Nyquist {rate_hz / 2}")
        self.channels = channels
        self.rate_hz = float(rate_hz)
        self.names = tuple(names) if names is not None else tuple(str(i) for i in range(channels))
        if len(self.names) != channels:
            raise ValueError(f"{len(self.names)} names given for {channels} channels")
        self.alpha_s, self.alpha_p, self.alpha_d, self.L = p.effective(rate_hz)

        n = p.frame_len(rate_hz)
        m = n // 2
        self._n, self._m = n, m
        self.bins = n // 2 + 1
        k = np.arange(n)
        self._win: FloatArray = np.sqrt(0.5 - 0.5 * np.cos(2.0 * np.pi * k / n))
        # Bins below the cut-off keep gain one (the first _kc bins).
        self._kc = int(np.count_nonzero(self.frequencies_hz < p.low_cut_hz)) \
            if p.low_cut_hz > 0 else 0
        # The baseline low-pass and its state (z1 of each channel, then z2 of each).
        self._iir = butter2_lowpass(p.low_cut_hz, rate_hz) if p.low_cut_hz > 0 else None
        self._zi: list[float] | None = None

        c, kb = channels, self.bins
        self._acc: FloatArray = np.zeros((m, c))     # the hop block being filled (rows = samples)
        self._xprev: FloatArray = np.zeros((m, c))   # the previous block, next to be output
        self._rprev: FloatArray = np.zeros((c, m))   # residual of the previous block (C, M)
        self._ctail: FloatArray = np.zeros((c, m))   # second half of the last removed frame
        self._S: FloatArray = np.zeros((c, kb))
        self._Smin: FloatArray = np.zeros((c, kb))
        self._Stmp: FloatArray = np.zeros((c, kb))
        self._Sf: FloatArray = np.zeros((c, kb))
        self._lam: FloatArray = np.zeros((c, kb))
        self._p: FloatArray = np.zeros((c, kb))
        self._P: FloatArray = np.zeros((c, kb))       # |Y|² of the last frame
        self._tmp: FloatArray = np.zeros((c, kb))
        self._I: NDArray[np.bool_] = np.zeros((c, kb), dtype=bool)
        self._R: FloatArray = np.zeros((c, kb))       # removed fraction 1 - G of each bin
        self._empty: FloatArray = np.zeros((0, c))
        self._empty.flags.writeable = False
        self._fill = 0
        # push_sample's samples not yet copied into _acc, flat (a list append is far cheaper
        # than a numpy row write; they go over in one copy when a push completes the hop).
        self._pend: list[float] = []
        self._npend = 0
        self._frames = 0
        self._pushed = 0
        self._emitted = 0
        self._flushed = False

        self._gain_log: list[FloatArray] | None = [] if keep_gains else None
        self._fixed_gain: float | None = None
        self._gain_track: FloatArray | None = None
        if isinstance(gains, np.ndarray):
            if gains.ndim != 3 or gains.shape[1:] != (kb, c):
                raise ValueError(f"gains must have shape (frames, {kb}, {c}), got {gains.shape}")
            self._gain_track = np.ascontiguousarray(gains, dtype=np.float64)
        elif gains is not None:
            self._fixed_gain = float(gains)

    # ------------------------------------------------------------------ properties
    @property
    def frame_len(self) -> int:
        """N, samples per frame at this rate."""
        return self._n

    @property
    def hop(self) -> int:
        """M = N/2."""
        return self._m

    @property
    def latency_samples(self) -> int:
        """Worst-case samples between an input sample and its final output (N - 1)."""
        return self._n - 1

    @property
    def latency_s(self) -> float:
        return self.latency_samples / self.rate_hz

    @property
    def pushed(self) -> int:
        """Input samples accepted so far."""
        return self._pushed + self._npend

    @property
    def emitted(self) -> int:
        """Output samples returned so far = input index of the next output sample."""
        return self._emitted

    @property
    def frames(self) -> int:
        """STFT frames processed so far."""
        return self._frames

    @property
    def frequencies_hz(self) -> FloatArray:
        """Centre frequency of each bin, shape (bins,)."""
        return np.arange(self.bins, dtype=np.float64) * (self.rate_hz / self._n)

    @property
    def cutoff_bins(self) -> int:
        """Number of low bins held at gain one."""
        return self._kc

    @property
    def noise_power(self) -> FloatArray:
        """Noise power estimate λ per bin after the last frame, shape (bins, channels).

        Units: (m/s²)² summed over the windowed frame, i.e. comparable to ``power``.
        """
        return self._lam.T.copy()

    @property
    def power(self) -> FloatArray:
        """Noisy power |Y|² of the last frame (of the residual), shape (bins, channels)."""
        return self._P.T.copy()

    @property
    def presence(self) -> FloatArray:
        """Signal presence probability p' per bin after the last frame, (bins, channels)."""
        return self._p.T.copy()

    @property
    def indicator(self) -> NDArray[np.bool_]:
        """Presence indicator I of the last frame (eq. 8), shape (bins, channels)."""
        return self._I.T.copy()

    @property
    def gain(self) -> FloatArray:
        """Spectral gain G applied to the last frame, shape (bins, channels)."""
        return 1.0 - self._R.T

    @property
    def gain_history(self) -> FloatArray:
        """Gains of every frame so far, shape (frames, bins, channels) (needs keep_gains)."""
        if self._gain_log is None:
            raise RuntimeError("construct with keep_gains=True to record the gains")
        if not self._gain_log:
            return np.zeros((0, self.bins, self.channels))
        return np.stack(self._gain_log).transpose(0, 2, 1).copy()

    # ------------------------------------------------------------------ input
    def _reject(self, x: FloatArray) -> None:
        row, col = (int(v) for v in np.argwhere(~np.isfinite(x))[0])
        raise ValueError(
            f"MCRA input channel {self.names[col]} sample {self._pushed + row} is "
            f"{float(x[row, col])!r}; samples must be finite")

    def _settle(self) -> None:
        """Copy push_sample's pending samples into the hop block."""
        n = self._npend
        if n:
            self._acc[self._fill:self._fill + n] = np.array(self._pend).reshape(n, self.channels)
            self._fill += n
            self._pushed += n
            self._pend.clear()
            self._npend = 0

    def push(self, x: FloatArray) -> FloatArray:
        """Add (n, channels) samples; return the (m, channels) samples that became final."""
        if self._flushed:
            raise RuntimeError("MCRA was flushed; make a new instance for a new stream")
        self._settle()
        if not isinstance(x, np.ndarray):
            x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.channels:
            raise ValueError(f"expected an (n, {self.channels}) array, got shape {x.shape}")
        if not np.isfinite(x).all():
            self._reject(x)
        n = x.shape[0]
        fill = self._fill
        m = self._m
        if fill + n < m:  # the common case when fed one sample at a time: copy and return
            self._acc[fill:fill + n] = x
            self._fill = fill + n
            self._pushed += n
            return self._empty
        blocks = (fill + n) // m
        used = blocks * m - fill
        rows = np.concatenate((self._acc[:fill], x[:used])) if fill else x[:used]
        out = self._run(rows, rows.shape[0])
        self._emitted += out.shape[0]
        rest = n - used
        self._acc[:rest] = x[used:]
        self._fill = rest
        self._pushed += n
        return out

    def push_sample(self, values: Sequence[float]) -> FloatArray:
        """Add one sample given as a sequence of ``channels`` floats (cheapest per-sample path)."""
        if len(values) != self.channels:
            raise ValueError(f"expected {self.channels} values, got {len(values)}")
        if not math.isfinite(sum(values)):  # one test for all; a sum can overflow: then each
            for col, v in enumerate(values):
                if not math.isfinite(v):
                    raise ValueError(
                        f"MCRA input channel {self.names[col]} sample {self.pushed} is {v!r}; "
                        "samples must be finite")
        if self._flushed:
            raise RuntimeError("MCRA was flushed; make a new instance for a new stream")
        self._pend.extend(values)
        self._npend += 1
        if self._fill + self._npend < self._m:
            return self._empty
        return self.push(self._empty)

    def flush(self) -> FloatArray:
        """End of stream: return every sample not yet returned (the zero-padded tail)."""
        if self._flushed:
            return self._empty
        self._settle()
        self._flushed = True
        m = self._m
        fill = self._fill
        # Pad with residual zeros: one block to complete the partial one, one more for its end.
        extra = m if fill else 0
        rows = np.zeros((m + extra, self.channels))
        rows[:fill] = self._acc[:fill]
        out = self._run(rows, fill)[:self._pushed - self._emitted]
        self._fill = 0
        self._emitted += out.shape[0]
        return out if out.shape[0] else self._empty

    def batch(self, x: FloatArray) -> FloatArray:
        """Whole recording in, same length out (equal to streaming plus ``flush``)."""
        if self.pushed or self._frames:
            raise RuntimeError("batch needs a fresh Mcra instance")
        head = self.push(x)
        tail = self.flush()
        return np.concatenate([head, tail]) if head.size else tail

    # ------------------------------------------------------------------ per-frame work
    def _residual(self, rows: FloatArray, real: int) -> FloatArray:
        """(C, k·M) residual of ``rows`` (baseline taken out); rows from ``real`` on are zero."""
        resid = np.zeros((self.channels, rows.shape[0]))
        if real:
            block = rows[:real]
            if self._iir is not None:
                c = self.channels
                if self._zi is None:  # steady state on the mean of the first hop (not on
                    # one noisy sample, whose offset would decay through the first frames)
                    first = block[:min(real, self._m)].mean(axis=0).tolist()
                    z1, z2 = steady_state(self._iir)
                    self._zi = [z1 * v for v in first] + [z2 * v for v in first]
                base = np.array(filter_rows(self._iir, block.ravel().tolist(), c, self._zi),
                                dtype=np.float64)  # the dtype given: no discovery per item
                np.subtract(block.T, base.reshape(real, c).T, out=resid[:, :real])
            else:
                resid[:, :real] = block.T
        return resid

    def _run(self, rows: FloatArray, real: int) -> FloatArray:
        """Process k complete blocks ``rows`` (k·M, C); the first ``real`` rows are samples.

        Returns the samples that became final: the block before each processed one. Long runs
        go in pieces of at most ``_MAX_FRAMES`` frames to bound the memory.
        """
        m = self._m
        k = rows.shape[0] // m
        if k > _MAX_FRAMES:
            step = _MAX_FRAMES * m
            return np.concatenate([self._run(rows[i:i + step], max(0, min(step, real - i)))
                                   for i in range(0, rows.shape[0], step)])
        c, n = self.channels, self._n
        resid = np.concatenate((self._rprev, self._residual(rows, real)), axis=1)
        self._rprev = resid[:, -m:].copy()
        # All frames of this push at once: (k, C, N) windowed, their spectra and powers. numpy
        # transforms each row on its own, so this equals frame-by-frame work bit for bit.
        halves = resid.reshape(c, k + 1, m).transpose(1, 0, 2)
        frames = np.concatenate((halves[:-1], halves[1:]), axis=2)
        frames *= self._win
        Y = np.fft.rfft(frames, axis=2)
        kb = self.bins
        Pp = np.empty((k, c, kb + 2))
        P = Pp[:, :, 1:-1]
        np.multiply(Y.real, Y.real, out=P)
        P += np.square(Y.imag)
        # Cohen's frequency smoothing, weights 1/4 1/2 1/4 (|Y|² mirrored at DC and Nyquist),
        # here without the factor 1/4, which is folded into eq. 2.
        Pp[:, :, 0] = Pp[:, :, 2]
        Pp[:, :, -1] = Pp[:, :, -3]
        Sf = Pp[:, :, :-2] + Pp[:, :, 2:]
        Sf += P
        Sf += P
        R = np.empty((k, c, kb))
        for j in range(k):
            self._frame(P[j], Sf[j], R[j])
            self._frames += 1
        removed = np.fft.irfft(R * Y, n=n, axis=2)
        removed *= self._win
        # Overlap-add: block j is the first half of frame j plus the second half of frame j-1.
        corr = removed[:, :, :m]
        corr[0] += self._ctail
        if k > 1:
            corr[1:] += removed[:-1, :, m:]
        self._ctail = removed[-1, :, m:].copy()
        skip = 1 if self._frames == k else 0  # the stream's first frame only completes padding
        # Output block j is x of the block before block j: the kept one, then rows[:-M].
        xs = np.concatenate((self._xprev, rows[:(k - 1) * m])) if k > 1 else self._xprev
        out = np.subtract(xs[skip * m:], corr[skip:].transpose(0, 2, 1).reshape(-1, c))
        self._xprev = rows[(k - 1) * m:].copy()
        return out

    def _frame(self, P: FloatArray, Sf: FloatArray, R: FloatArray) -> None:
        """MCRA recursion for one frame: power P and 4x-smoothed power Sf (C, bins) in, the
        removed fraction R = 1 - G out."""
        tmp = self._tmp
        S, Smin, Stmp = self._S, self._Smin, self._Stmp
        first = self._frames == 0
        if first:
            # The first frame is half padding (the stream starts at its centre), so it holds
            # half the power of a full frame: double it to initialise the statistics.
            np.multiply(Sf, 0.5, out=S)
            Smin[:] = S
            Stmp[:] = S
            self._lam[:] = S  # the frequency-smoothed power: less variance than |Y|²
        else:
            S *= self.alpha_s
            np.multiply(Sf, 0.25 * (1.0 - self.alpha_s), out=tmp)
            S += tmp                                    # eq. 2
            if self._frames % self.L == 0:              # eqs. 5-6: restart the search window
                np.minimum(Stmp, S, out=Smin)
                Stmp[:] = S
            else:                                       # eqs. 3-4
                np.minimum(Smin, S, out=Smin)
                np.minimum(Stmp, S, out=Stmp)
        # eqs. 7-9: presence indicator on S/S_min > δ (as S > δ·S_min: no division), averaged.
        np.multiply(Smin, self.params.delta, out=tmp)
        np.greater(S, tmp, out=self._I)
        p = self._p
        p *= self.alpha_p
        np.multiply(self._I, 1.0 - self.alpha_p, out=tmp)
        p += tmp
        if self._gain_track is not None:
            np.subtract(1.0, self._gain_track[self._frames].T, out=R)
        elif self._fixed_gain is not None:
            R.fill(1.0 - self._fixed_gain)
        elif self._flushed and self._frames >= 2:
            # The frames that flush() pads with zeros hold the gains of the last full frame: a
            # truncated frame smears every tone into bins whose noise estimate is low.
            R[:] = self._R
        else:
            # Magnitude subtraction |Y| - sqrt(λ(l)): R = min(sqrt(λ/|Y|²), 1 - floor). λ(l) is
            # estimated from the frames before this one, so a transient does not remove itself.
            # (|Y|² is bounded below so that λ/|Y|² stays finite; those bins hit the floor.)
            lam = self._lam
            np.multiply(lam, 1e-12, out=R)
            R += _TINY
            np.maximum(R, P, out=R)
            np.divide(lam, R, out=R)
            np.sqrt(R, out=R)
            np.minimum(R, 1.0 - self.params.floor, out=R)
        R[:, :self._kc] = 0.0
        self._R[:] = R
        self._P[:] = P
        if self._gain_log is not None:
            self._gain_log.append(1.0 - R)
        if not first:
            # eqs. 10-11 with the noisy power |Y|²: λ(l+1) = α̃_d λ + (1 - α̃_d) |Y|² with
            # α̃_d = α_d + (1 - α_d) p', i.e. λ += (1 - α_d)(1 - p')(|Y|² - λ).
            lam = self._lam
            w = 1.0 - self.alpha_d
            np.multiply(p, -w, out=tmp)
            tmp += w
            d = self._Sf
            np.subtract(P, lam, out=d)
            d *= tmp
            lam += d


def white_noise_false_presence(params: McraParams | None = None, rate_hz: float = 200.0,
                               frames: int | None = None, channels: int = 3,
                               seed: int = 1) -> float:
    """Fraction of bin-frames flagged present (I = 1) on unit white noise.

    Counts bins at or above the cut-off (except Nyquist) after the first 2L frames; ``frames``
    defaults to 2L + 400.
    """
    mcra = Mcra(params, channels=channels, rate_hz=rate_hz)
    if frames is None:
        frames = 2 * mcra.L + 400
    rng = np.random.default_rng(seed)
    hop = mcra.hop
    flagged = 0
    counted = 0
    lo = max(mcra.cutoff_bins, 1)
    for _ in range(frames):
        mcra.push(rng.standard_normal((hop, channels)))
        if mcra.frames > 2 * mcra.L:
            ind = mcra.indicator[lo:-1]
            flagged += int(ind.sum())
            counted += ind.size
    if counted == 0:
        raise ValueError(f"{frames} frames are too few: the first 2L = {2 * mcra.L} are skipped")
    return flagged / counted


def calibrate_delta(params: McraParams | None = None, target: float = 0.01,
                    rate_hz: float = 200.0, frames: int | None = None) -> float:
    """δ giving ``target`` false presence on white noise for these parameters (bisection)."""
    base = params if params is not None else McraParams()
    lo, hi = 1.0 + 1e-6, 20.0
    for _ in range(14):  # on log δ; the rate falls monotonically as δ grows
        mid = math.sqrt(lo * hi)
        rate = white_noise_false_presence(replace(base, delta=mid), rate_hz, frames=frames)
        if rate > target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)
