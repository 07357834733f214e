"""``aided-ins fake dmars|kvh|wheels --link PATH``: a fake device on a pseudo-terminal.

For the bench: the fake's bytes come from the truck simulator's ``--scenario`` (or a synthetic
drive with ``--synthetic``), paced in real time or ``--speed`` times faster, with faults on
demand. ``PATH`` becomes a symlink to the pseudo-terminal (for ``wheels``: a fake SLCAN adapter
that python-can's ``slcan`` interface opens). Runs until interrupted or ``--duration`` (seconds
of device time). Each device is its own sub-command with only its own options (``aided-ins
fake kvh --help``).

For a bench of separate processes (``daemon.bench``): ``--data FILE.npz`` takes the streams
(``imu``, ``yaw``, ``ticks``) the bench simulated once, and ``--start-at T`` puts sample 0 at
host monotonic ``T``, shared by all the fakes so the devices are in step; a fake started after
``T`` (a restart) resumes with the sample due then, as a device unplugged and plugged back in.
The pty exists at once and answers the host while it waits for its first sample.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from types import FrameType
from typing import TYPE_CHECKING

import numpy as np

from daemon.cli_types import UsageError, add_duration, add_seed, integer, number

if TYPE_CHECKING:
    from drivers.streams import FloatArray, Streams

NAME = "fake"
HELP = "run a fake DMARS-I, KVH DSP-5000 or CAN wheel node on a pseudo-terminal"



def _common(p: argparse.ArgumentParser) -> None:
    """What every fake has: where it appears, what it sends, how fast, for how long, faults."""
    p.add_argument("--link", required=True, help="symlink to create for the pty")
    p.add_argument("--speed", type=number(0.0, strictly=True), default=1.0, metavar="X",
                   help="device time per wall-clock second (default 1: real time)")
    add_seed(p, what=" (also the faults' random numbers)")
    p.add_argument("--scenario", default="ntu-loop", help="simulator scenario")
    p.add_argument("--synthetic", action="store_true",
                   help="a synthetic drive instead of the simulator")
    p.add_argument("--data", default=None, metavar="FILE.npz",
                   help="streams imu, yaw, ticks from a file instead of the simulator")
    p.add_argument("--start-at", type=number(), default=None, metavar="T",
                   help="host monotonic s at which sample 0 is due (default: now)")
    p.add_argument("--tick", type=number(0.0, strictly=True), default=0.02, metavar="S",
                   help="longest sleep, s (samples and host commands wake it sooner)")
    add_duration(p, "stop after S seconds of device time, S / --speed of wall time "
                    "(default: run until interrupted)")
    p.add_argument("--no-loop", action="store_true", help="stop at the end of the stream")
    p.add_argument("--stay", action="store_true",
                   help="with --no-loop: stay attached and silent after the end")
    g = p.add_argument_group("faults")
    rate, seconds = number(0.0, maximum=1.0), number(0.0)
    g.add_argument("--corrupt-rate", type=rate, default=0.0, help="per byte")
    g.add_argument("--drop-rate", type=rate, default=0.0, help="per byte")
    g.add_argument("--garbage-per-s", type=seconds, default=0.0, help="bursts per second")
    g.add_argument("--garbage-max-bytes", type=integer(1), default=64)
    g.add_argument("--stall-every", type=seconds, default=0.0, help="seconds between stalls")
    g.add_argument("--stall-for", type=seconds, default=0.5, help="stall length, s")
    g.add_argument("--vanish-every", type=seconds, default=0.0,
                   help="seconds between disappearances of the pty and its link")
    g.add_argument("--vanish-for", type=seconds, default=1.0, help="absence length, s")
    g.add_argument("--invalid-rate", type=rate, default=0.0,
                   help="per sample: the device flags it invalid")
    g.add_argument("--counter-jump-rate", type=rate, default=0.0,
                   help="per sample: the device's counter skips ahead")


def _mounting(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mounting", default="0,0,0", metavar="ROLL,PITCH,YAW",
                   help="device mounting in degrees (device -> vehicle, ZYX)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # One sub-command per device, so each shows and accepts only its own options.
    sub = parser.add_subparsers(dest="device", metavar="DEVICE", required=True)
    dmars = sub.add_parser("dmars", help="DMARS-I IMU on a serial pty",
                           description="A fake DMARS-I IMU on a pseudo-terminal.")
    _common(dmars)
    dmars.add_argument("--preset", choices=("dmars-19", "kvh-format-a"), default="dmars-19",
                       help="frame layout (default dmars-19)")
    _mounting(dmars)
    dmars.add_argument("--counter-jump", type=integer(1), default=1000, metavar="TICKS",
                       help="size of a --counter-jump-rate jump, ticks (default 1000)")
    kvh = sub.add_parser("kvh", help="KVH DSP-5000 yaw gyro on a serial pty",
                         description="A fake KVH DSP-5000 yaw gyro on a pseudo-terminal.")
    _common(kvh)
    kvh.add_argument("--preset", choices=("dsp-ascii", "dsp-binary"), default="dsp-ascii",
                     help="output format (default dsp-ascii)")
    kvh.add_argument("--output-mode", choices=("R", "A", "P"), default="R",
                     help="output at power-up: R rate, A incremental angle, P integrated "
                          "angle (the host may command another; default R)")
    _mounting(kvh)
    wheels = sub.add_parser("wheels", help="rear-wheel encoder node behind a fake SLCAN adapter",
                            description="A fake CAN wheel-encoder node behind a fake SLCAN "
                                        "adapter on a pseudo-terminal.")
    _common(wheels)
    wheels.add_argument("--dbc", default=None, metavar="FILE",
                        help="DBC file (default: the one shipped with the package)")
    for p in (dmars, kvh, wheels):
        p.set_defaults(usage_parser=p)


def run(args: argparse.Namespace) -> int:
    from drivers.fake_base import FakeSource, Faults, PacedRunner
    from drivers.mounting import Mounting
    from drivers.pty_link import PtyLink
    from drivers.streams import resample

    try:
        roll, pitch, yaw = (float(x) for x in getattr(args, "mounting", "0,0,0").split(","))
    except ValueError:
        raise UsageError("--mounting wants ROLL,PITCH,YAW in degrees") from None
    faults = Faults(
        corrupt_rate=args.corrupt_rate, drop_rate=args.drop_rate,
        garbage_per_s=args.garbage_per_s, garbage_max_bytes=args.garbage_max_bytes,
        stall_every_s=args.stall_every, stall_s=args.stall_for,
        vanish_every_s=args.vanish_every, vanish_s=args.vanish_for,
        invalid_rate=args.invalid_rate, counter_jump_rate=args.counter_jump_rate,
        counter_jump=getattr(args, "counter_jump", 1000),  # dmars only: its tick counter
    )
    mounting = Mounting(roll, pitch, yaw)
    try:
        streams = _streams(args)
    except (OSError, KeyError, ValueError) as exc:
        raise UsageError(f"--data/--scenario: {exc}") from None
    preset = getattr(args, "preset", "")
    stream = {"dmars": streams.imu, "kvh": streams.yaw, "wheels": streams.ticks}[args.device]
    if args.device == "kvh" and preset == "dsp-binary":
        stream = resample(stream, 1000.0)
    first, start_at = 0, args.start_at
    if start_at is not None:
        first, start_at = _resume(stream, start_at, args.speed)
        if first >= stream.shape[0]:
            return 0  # the stream ended before this fake got going
        stream = stream[first:]
    source: FakeSource
    try:
        if args.device == "dmars":
            from drivers.fake_dmars import FakeDmars

            source = FakeDmars(stream, preset=preset, mounting=mounting, faults=faults,
                               seed=args.seed, start_counter=first)
        elif args.device == "kvh":
            from drivers.fake_kvh import FakeKvh

            source = FakeKvh(stream, preset=preset, mode=args.output_mode, mounting=mounting,
                             faults=faults, seed=args.seed)
        else:
            from drivers.fake_wheels import FakeWheels

            source = FakeWheels(stream, dbc=args.dbc, faults=faults, seed=args.seed)
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    runner = PacedRunner(source, PtyLink(args.link), speed=args.speed, faults=faults,
                         seed=args.seed, loop=not args.no_loop, tick_s=args.tick)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        runner.start(at=start_at)
    except OSError as exc:
        raise UsageError(f"--link: cannot create {args.link}: {exc}") from None
    print(f"fake {args.device} ({streams.source}) on {args.link} -> {runner.link.slave_name}",
          file=sys.stderr, flush=True)
    try:
        if start_at is not None and not stop.wait(max(0.0, start_at - time.monotonic())):
            print(f"fake {args.device} sending from sample {first}", file=sys.stderr, flush=True)
        # --duration is device time, like the samples'.
        until = (time.monotonic() + args.duration / args.speed if args.duration is not None
                 else math.inf)
        while not stop.is_set() and (args.stay or not runner.done.is_set()):
            stop.wait(min(0.1, max(0.0, until - time.monotonic())))
            if time.monotonic() >= until:
                break
    finally:
        runner.stop()
    return 0


def _streams(args: argparse.Namespace) -> Streams:
    from drivers.streams import Streams, synthetic

    if args.data:
        with np.load(args.data) as data:
            return Streams(data["imu"], data["yaw"], data["ticks"], f"file:{args.data}")
    return synthetic(seed=args.seed) if args.synthetic else from_simulator(args.scenario, args.seed)


def from_simulator(scenario: str = "ntu-loop", seed: int = 0) -> Streams:
    """The truck simulator's streams (``fusion.sim``) in the fakes' arrays."""
    from drivers.streams import Streams
    from fusion.sim import simulate

    run = simulate(scenario, seed)
    ds = run.dataset
    return Streams(np.asarray(ds.imu), np.asarray(ds.yaw_gyro), np.asarray(run.wheel_ticks),
                   f"sim:{scenario}")


def _resume(stream: FloatArray, start_at: float, speed: float) -> tuple[int, float]:
    """(first sample, when it is due): sample 0 at ``start_at``, or — started late — the sample
    a device that never stopped would send a moment from now (the time to get going)."""
    from drivers.fake_base import sample_schedule

    lead_s = 0.3
    now = time.monotonic()
    if now + lead_s <= start_at:
        return 0, start_at
    rel, _ = sample_schedule(stream[:, 0])
    first = int(np.searchsorted(rel, (now + lead_s - start_at) * speed))
    if first >= stream.shape[0]:
        return first, start_at
    return first, start_at + float(rel[first]) / speed
