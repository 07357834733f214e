"""``aided-ins listen``: subscribe to a daemon's pose and status and print them with their rate.

This is the example to copy for a consumer: open a zenoh session that connects to the daemon
(or to a router), subscribe to ``<prefix>/pose`` and ``<prefix>/status``, decode the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from collections import deque
from typing import Any

from daemon.exit_codes import EX_UNAVAILABLE

NAME = "listen"
HELP = "print the poses and status a daemon publishes over zenoh, with their rates"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="zenoh endpoint of the daemon or a router "
                             "(repeatable; default tcp/127.0.0.1:7447)")
    parser.add_argument("--prefix", default="truck/nav", help="key prefix (default truck/nav)")
    parser.add_argument("--mode", choices=("client", "peer"), default="client",
                        help="zenoh mode of this listener (default client)")
    parser.add_argument("--all", action="store_true",
                        help="print every pose as JSON (default: one summary line a second)")
    parser.add_argument("--count", type=int, default=0,
                        help="exit after this many poses (default: run until interrupted)")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="exit after this many seconds (default: run until interrupted)")


def _summary(pose: dict[str, Any], rate_hz: float) -> str:
    nan3 = [math.nan] * 3
    ned = pose.get("ned_m", nan3)
    rpy = pose.get("rpy_deg", nan3)
    std = pose.get("std", {}).get("ned_m", nan3)
    return (f"pose #{pose.get('seq')} {pose.get('state')}  {rate_hz:6.1f} Hz  "
            f"N {ned[0]:9.2f} E {ned[1]:9.2f} D {ned[2]:7.2f} m  "
            f"yaw {rpy[2]:6.1f} deg  std N/E {std[0]:.2f}/{std[1]:.2f} m")


def run(args: argparse.Namespace) -> int:
    import zenoh

    from daemon.zenoh_io import open_session

    endpoints = args.connect or ["tcp/127.0.0.1:7447"]
    prefix = args.prefix.rstrip("/")
    lock = threading.Lock()
    arrivals: deque[float] = deque(maxlen=2000)
    latest: list[dict[str, Any]] = []
    count = 0
    done = threading.Event()

    def on_pose(sample: zenoh.Sample) -> None:
        nonlocal count
        try:
            pose = json.loads(sample.payload.to_bytes())
        except ValueError:
            print(f"undecodable pose on {sample.key_expr}", file=sys.stderr)
            return
        with lock:
            arrivals.append(time.monotonic())
            latest[:] = [pose]
            count += 1
            if args.all:
                print(json.dumps(pose), flush=True)
            if args.count and count >= args.count:
                done.set()

    def on_status(sample: zenoh.Sample) -> None:
        with lock:
            print(f"status {sample.payload.to_bytes().decode(errors='replace')}", flush=True)

    def on_alive(sample: zenoh.Sample) -> None:
        with lock:
            what = "up" if sample.kind == zenoh.SampleKind.PUT else "gone"
            print(f"daemon {sample.key_expr} {what}", flush=True)

    try:
        session = open_session(args.mode, connect=endpoints)
    except zenoh.ZError as exc:
        print(f"aided-ins listen: cannot open zenoh session: {exc}", file=sys.stderr)
        return EX_UNAVAILABLE
    subs = [
        session.declare_subscriber(f"{prefix}/pose", on_pose),
        session.declare_subscriber(f"{prefix}/status", on_status),
        session.liveliness().declare_subscriber(f"{prefix}/alive", on_alive, history=True),
    ]
    print(f"listening on {prefix}/** via {', '.join(endpoints)}", file=sys.stderr, flush=True)
    start = time.monotonic()
    try:
        while not done.wait(1.0):
            now = time.monotonic()
            with lock:
                recent = [t for t in arrivals if t > now - 1.0]
                if latest and not args.all:
                    print(_summary(latest[0], float(len(recent))), flush=True)
                elif not latest:
                    print("no poses yet", flush=True)
            if args.duration and now - start >= args.duration:
                break
    except KeyboardInterrupt:
        pass
    finally:
        for s in subs:
            s.undeclare()
        session.close()
    return 0
