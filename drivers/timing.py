"""Host time stamps for device samples: remove receive jitter with the device's counter.

A sample is received some variable delay after it was measured (UART, USB polling, scheduling),
never before. With a counter ticking at a known rate, ``t = offset + index / rate`` where the
offset is the lower envelope of ``host receipt time - index / rate`` over a sliding window: the
least-delayed samples pin it, the jitter of the others goes away. ``latency_s`` (the frame's own
transmission time, which even the least-delayed sample suffers) is subtracted.

The window is one of device time (of the counter), not of receipt: when the host stalls, the
samples measured meanwhile arrive late, in a burst, and the minimum from before the stall is
still the one that dates them (a window of receipt time forgot it while nothing came, and then
stamped the burst as it arrived, seconds late). And the offset rises no faster than two clocks
can drift apart (``max_drift``, once the rate is known) unless the rise holds for a window of
both clocks, so a stall longer than the window does not date its backlog by its receipt either,
while samples that were lost (a counter-less device's line count falls short) still move it.

A small rolling counter (a wheel node's 4 bits) hides a loss of whole wraps: 320 frames lost in
a stall look like none, the index falls 320 short, and the prompt frames after it come late by
exactly 3.2 s, which the cap takes for a late burst. Batches that keep coming late by about a
whole number ``m`` of wraps (of ``wrap`` samples each), and by 0.1 s or more, for
``wrap_hold_s`` of both clocks are prompt frames after such a loss, not a burst (which drains
back to the cap): the index moves on by ``m * wrap`` there and then. A shift made wrongly — a
queue that stays that late for that long with nothing lost — stamps its samples that much late
until it drains; then the offset falls back (a fall is always taken) and the stamps stay put
(they never go back) until the device's time catches up. The check needs a wrap of 20 ms or
more (a tolerance above receipt jitter) and a rate that is off by little over the window.

When the device rate is only nominal (KVH ±3 %, wheel node crystal), ``learn_rate`` fits it
over a long window, as the slope of the lower envelope too: through the least-delayed sample of
each of several stretches (a Theil-Sen line, so a stretch that was all backlog does not tilt
it). A least-squares line through every receipt leans towards a stall's late samples: host
stalls of 0.4-5 s put ±1.2 % into the rate (the stalls of ``tests/drivers``' clock test), and
with it into every wheel speed. Each fit is scored by how far its stretches' least delays lie
off its line over its span (a step between them, a loss, spreads them too); the first is taken
only when it beats the nominal's tolerance (``rate_tolerance``), a later one only when it scores
as well as the last one taken: on a busy host a line through the few seconds after the anchors
were cleared came out 0.3-0.7 % off.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np


class CounterClock:
    """Maps an unwrapped sample index (int, +1 per device sample) to host monotonic seconds.

    Cheap per batch, since a reader calls it on every read: the lower envelope is a sliding
    minimum (a monotonic deque, amortised O(1)) and the rate is refitted at most once per
    ``refit_s`` of host time (it drifts slowly).
    """

    #: Stretches of the rate window whose least-delayed samples the rate is fitted through.
    RATE_STRETCHES = 8
    #: The shortest counter period (wrap / rate, s) the whole-wrap check works with.
    WRAP_MIN_S = 0.02
    #: Lateness (s) below which no loss of wraps is looked for, whatever the wrap.
    WRAP_LATE_MIN_S = 0.1
    #: Seconds in which the score a refit must reach doubles.
    RATE_AGEING_S = 60.0
    #: The least spread a fit's score assumes: a millisecond of receipt jitter.
    RATE_FLOOR_S = 1e-3

    def __init__(self, rate_hz: float, *, window_s: float = 2.0, latency_s: float = 0.0,
                 learn_rate: bool = False, rate_window_s: float = 20.0,
                 refit_s: float = 1.0, max_drift: float = 1e-3, wrap: int = 0,
                 wrap_hold_s: float = 0.25, rate_tolerance: float = 0.03) -> None:
        self.nominal_rate_hz = rate_hz
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.latency_s = latency_s
        self.learn_rate = learn_rate
        self.rate_window_s = rate_window_s
        self.refit_s = refit_s
        # How fast the offset may rise (s per s of device time) once the rate is known: ten
        # times a crystal's tolerance, far more than a learnt rate is still off by; a lost
        # line (a counter-less device's index one short, 10 ms) is absorbed within 10 s.
        self.max_drift = max_drift
        if wrap and wrap / rate_hz < self.WRAP_MIN_S:
            raise ValueError(f"a counter wrapping every {wrap / rate_hz * 1e3:.1f} ms cannot "
                             f"be told from receipt jitter (wrap=0 for this device)")
        self.wrap = wrap  # the device counter's modulus in samples (0: none or never aliased)
        self.wrap_hold_s = wrap_hold_s
        self._shift = 0  # samples lost in whole wraps, added to every index
        # (host time, index, least lateness) of a stretch of batches late by most of a wrap
        self._late: tuple[float, int, float] | None = None
        self._rate_known = not learn_rate
        # How far off the nominal rate may be (a crystal's tolerance, a datasheet's)
        self.rate_tolerance = rate_tolerance
        # the score (relative rate error bound) of the rate fit last taken, and when
        self._fit_score = rate_tolerance if learn_rate else 0.0
        self._fit_t = -np.inf
        self._anchors: deque[tuple[float, int]] = deque()  # (host time, index), one per batch
        # (index, host time - index / rate) with increasing second element: its head is the
        # minimum over the window.
        self._envelope: deque[tuple[int, float]] = deque()
        # (index, time) of the last stamp before the latency: the offset's rise is capped from
        # it (a time, so a refitted rate does not move it)
        self._pin: tuple[int, float] | None = None
        self._above: tuple[float, int] | None = None  # (host time, index) the rise began
        self._last_fit = -np.inf
        self._last_t = -np.inf

    def rescaled(self, factor: float) -> CounterClock:
        """A new clock like this one for a device running ``factor`` times as fast (the
        bench's time scale): every setting kept, nothing learnt."""
        return CounterClock(self.nominal_rate_hz * factor, window_s=self.window_s,
                            latency_s=self.latency_s, learn_rate=self.learn_rate,
                            rate_window_s=self.rate_window_s, refit_s=self.refit_s,
                            max_drift=self.max_drift, wrap=self.wrap,
                            wrap_hold_s=self.wrap_hold_s, rate_tolerance=self.rate_tolerance)

    def reset(self) -> None:
        """The counter restarted or jumped: forget the fit (the rate estimate, its score and
        the index shift stay: the index is the reader's, it goes on counting)."""
        self._anchors.clear()
        self._envelope.clear()
        self._pin = None
        self._above = None
        self._late = None

    def _push_envelope(self, host_t: float, index: int) -> None:
        env = self._envelope
        value = host_t - index / self.rate_hz
        while env and env[-1][1] >= value:
            env.pop()
        env.append((index, value))

    def _refit_rate(self, host_t: float) -> None:
        self._last_fit = host_t
        a = np.array(self._anchors, dtype=np.float64)
        if a.shape[0] < 2 * self.RATE_STRETCHES or a[-1, 0] - a[0, 0] < 2.0:
            return
        # The least-delayed anchor of each of RATE_STRETCHES runs of consecutive anchors, then
        # the median of the slopes between those a quarter of the window or more apart (index
        # per host second).
        h, i = a[:, 0] - a[0, 0], a[:, 1] - a[0, 1]
        delay = h - i / self.rate_hz
        low = [int(k[np.argmin(delay[k])])
               for k in np.array_split(np.arange(a.shape[0]), self.RATE_STRETCHES)]
        hl, il = h[low], i[low]
        dh = hl[None, :] - hl[:, None]
        pairs = np.triu(dh > 0.25 * (hl[-1] - hl[0]), 1)
        if not pairs.any():
            return
        slope = float(np.median((il[None, :] - il[:, None])[pairs] / dh[pairs]))
        if not 0.8 * self.nominal_rate_hz < slope < 1.2 * self.nominal_rate_hz:
            return
        resid = hl - il / slope
        spread = float(resid.max() - resid.min())
        # The stretches' least delays lie on one line, within ``spread``: the rate's error is
        # within a few times the spread over the span (the fit's score). A step between them
        # (samples lost, counter wraps hidden, a stretch all backlog) tilts a line by the step
        # over the window (a 0.4 s step: 9 %) and spreads it as much. The first fit is taken
        # when it beats the nominal's tolerance, a later one when it scores as well as the one
        # taken (the bar doubling each RATE_AGEING_S since): after the anchors were cleared (a
        # loss), a line through a few seconds of a busy host's receipts came out 0.3-0.7 % off
        # and stayed in the wheel speeds for the next 20 s.
        score = 3.0 * max(spread, self.RATE_FLOOR_S) / float(hl[-1] - hl[0])
        bar = self._fit_score
        if self._rate_known:
            bar *= 2.0 ** min((host_t - self._fit_t) / self.RATE_AGEING_S, 30.0)
        if score > bar:
            return
        self._fit_score, self._fit_t = score, host_t
        self.rate_hz = slope
        self._rate_known = True
        self._envelope.clear()  # its values depend on the rate
        for hh, ii in self._anchors:
            self._push_envelope(hh, ii)

    def _lost_in_wraps(self, host_t: float, last: int, pin: tuple[int, float]) -> int:
        """Samples lost in whole counter wraps before batch ``last`` (see the module
        docstring), once its stretch of late batches has held; else 0."""
        rate = self.rate_hz
        period = self.wrap / rate
        late = host_t - pin[1] - (last - pin[0]) / rate  # behind the last stamp's offset
        s = self._late
        # a rate off by its score drifts the offset over the window: it must stay well
        # inside the quarter wrap a lateness is matched to
        if (late < max(0.75 * period, self.WRAP_LATE_MIN_S)
                or self._fit_score * self.window_s > 0.125 * period):
            self._late = None
            return 0
        if s is None:
            self._late = (host_t, last, late)
            return 0
        least = min(s[2], late)
        if host_t - s[0] < self.wrap_hold_s or last - s[1] < self.wrap_hold_s * rate:
            self._late = (s[0], s[1], least)
            return 0
        self._late = None
        m = round(least / period)
        return m * self.wrap if abs(least - m * period) < 0.25 * period else 0

    def stamp(self, index: Sequence[int], host_t: float) -> list[float]:
        """Times of samples ``index`` (ascending) all received by ``host_t``.

        Plain Python: at a device's own pace a read holds one sample, where numpy's per-call
        overhead would be most of a reader's CPU.
        """
        if not len(index):
            return []
        shift = self._shift
        last = int(index[-1]) + shift
        anchors = self._anchors
        pin = self._pin
        if self.wrap and pin is not None:
            lost = self._lost_in_wraps(host_t, last, pin)
            if lost:
                shift = self._shift = shift + lost
                last += lost
                # the receipts before pair other indices with host time (as below)
                anchors.clear()
                self._above = None
        anchors.append((host_t, last))
        span = max(self.window_s, self.rate_window_s if self.learn_rate else 0.0) * self.rate_hz
        while len(anchors) > 2 and last - anchors[0][1] > span:
            anchors.popleft()
        self._push_envelope(host_t, last)
        if self.learn_rate and host_t - self._last_fit >= self.refit_s:
            self._refit_rate(host_t)
        env = self._envelope
        oldest = last - self.window_s * self.rate_hz
        while env[0][0] < oldest:
            env.popleft()
        offset, rate, latency = env[0][1], self.rate_hz, self.latency_s
        if pin is not None:
            # The last sample's time at most the clocks' drift later than the last batch's
            # time and the samples between: a faster rise is a late burst, not the clock...
            # (until a rate is fitted, the nominal's: off by up to its tolerance)
            drift = self.max_drift if self._rate_known else max(self.max_drift,
                                                                 2.0 * self.rate_tolerance)
            cap = pin[1] + (1.0 + drift) * max(last - pin[0], 0) / rate - last / rate
            if offset <= cap:
                self._above = None
            else:
                above = self._above
                if above is None:
                    above = self._above = (host_t, last)
                # ...unless the rise holds for a window of both clocks: then samples were lost
                # (a counter-less device's line count fell short, a small counter wrapped
                # over them), and the rise is the device's. The receipts before it pair other
                # indices with host time: a rate fitted across it came out 3-19 % slow.
                if (host_t - above[0] < self.window_s
                        or last - above[1] < self.window_s * rate):
                    offset = cap
                else:
                    anchors.clear()
                    anchors.append((host_t, last))
        self._pin = (last, offset + last / rate)
        floor = self._last_t
        # never earlier than what was already published: time stamps are monotonic per device
        t = [max(offset + (i + shift) / rate - latency, floor) for i in index]
        self._last_t = t[-1]
        return t


class Unwrapper:
    """Unwraps a counter modulo ``modulus`` into a growing index; reports discontinuities.

    A step of more than ``max_step`` counts, or of zero, is a discontinuity (device restart,
    counter jump, long outage): the caller resets its clock there.
    """

    def __init__(self, modulus: int, max_step: int) -> None:
        self.modulus = modulus
        self.max_step = max_step
        self._prev: int | None = None
        self._index = 0

    def reset(self) -> None:
        self._prev = None

    def unwrap(self, counters: Sequence[int]) -> tuple[list[int], int]:
        """(index per counter, position of the last discontinuity in this batch or -1)."""
        mod, max_step = self.modulus, self.max_step
        prev = self._prev
        i = self._index
        jump = -1
        out = []
        for k, c in enumerate(counters):
            c = int(c)
            step = (c - prev) % mod if prev is not None else 0
            if step == 0 or step > max_step:
                step = 1
                jump = k
            i += step
            out.append(i)
            prev = c
        self._index = i
        self._prev = prev
        return out, jump
