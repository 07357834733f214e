"""One bench fake device process: ``python -m daemon.bench_fake dmars|kvh|wheels ...``.

The same fakes as ``aided-ins fake`` (``drivers.fake_*`` on a ``drivers.pty_link``), with what a
bench of three separate processes needs on top:

- ``--data FILE.npz``: the streams (``imu``, ``yaw``, ``ticks``) the bench simulated once;
- ``--start-at T``: host monotonic time (shared by all processes) at which sample 0 is due,
  so the three devices are in step; a fake started after ``T`` (a restart) resumes with the
  sample due now, as a device that was unplugged and plugged back in.

The pty link is created at once, so the daemon is attached before the first byte flows.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Sequence
from types import FrameType

import numpy as np


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m daemon.bench_fake")
    p.add_argument("device", choices=["dmars", "kvh", "wheels"])
    p.add_argument("--data", required=True, help="npz with imu, yaw, ticks arrays")
    p.add_argument("--link", required=True)
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--start-at", type=float, required=True, help="host monotonic s of sample 0")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--garbage-per-s", type=float, default=0.0)
    p.add_argument("--invalid-rate", type=float, default=0.0)
    p.add_argument("--loop", action="store_true", help="loop the stream (long runs)")
    p.add_argument("--tick", type=float, default=0.02,
                   help="longest sleep, s (samples and host commands wake it sooner)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from drivers.fake_base import FakeSource, Faults, PacedRunner, sample_schedule
    from drivers.pty_link import PtyLink

    data = np.load(args.data)
    stream = {"dmars": data["imu"], "kvh": data["yaw"], "wheels": data["ticks"]}[args.device]
    rel, _ = sample_schedule(stream[:, 0])
    # Resume where a device that never stopped would be now (plus the time to get going).
    lead_s = 0.3
    first_due = args.start_at
    i0 = 0
    now = time.monotonic()
    if now + lead_s > args.start_at:
        i0 = int(np.searchsorted(rel, (now + lead_s - args.start_at) * args.speed))
        if i0 >= stream.shape[0]:
            return 0
        first_due = args.start_at + rel[i0] / args.speed
    part = stream[i0:]
    faults = Faults(garbage_per_s=args.garbage_per_s, invalid_rate=args.invalid_rate)
    source: FakeSource
    if args.device == "dmars":
        from drivers.fake_dmars import FakeDmars

        source = FakeDmars(part, start_counter=i0, faults=faults, seed=args.seed)
    elif args.device == "kvh":
        from drivers.fake_kvh import FakeKvh

        source = FakeKvh(part, faults=faults, seed=args.seed)
    else:
        from drivers.fake_wheels import FakeWheels

        source = FakeWheels(part, faults=faults, seed=args.seed)
    link = PtyLink(args.link)
    link.open()
    runner = PacedRunner(source, link, speed=args.speed, faults=faults, seed=args.seed,
                         loop=args.loop, tick_s=args.tick)
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    # Answer the host (SLCAN open, KVH mode) while waiting for the start.
    while not stop.is_set() and time.monotonic() < first_due:
        host = link.read(0.0)
        if host:
            link.write(source.command(host))
        stop.wait(min(0.01, max(0.0, first_due - time.monotonic())))
    if stop.is_set():
        link.close()
        return 0
    runner.start(at=first_due)
    print(f"bench fake {args.device} on {args.link} from sample {i0}", file=sys.stderr,
          flush=True)
    # At the end of the stream the device stays attached and silent until stopped.
    stop.wait()
    runner.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
