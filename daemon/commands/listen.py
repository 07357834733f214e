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

from daemon.cli_types import UsageError, add_duration, integer, number
from daemon.exit_codes import EX_UNAVAILABLE

NAME = "listen"
HELP = "print the poses and status a daemon publishes over zenoh, with their rates"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="zenoh endpoint of the daemon or a router "
                             "(repeatable; default tcp/127.0.0.1:7447)")
    parser.add_argument("--prefix", default="truck/nav", help="key prefix (default truck/nav)")
    parser.add_argument("--zenoh-mode", choices=("client", "peer"), default="client",
                        help="zenoh mode of this listener (default client)")
    parser.add_argument("--all", action="store_true",
                        help="print every pose as JSON (default: one summary line a second)")
    parser.add_argument("--count", type=integer(0), default=0, metavar="N",
                        help="exit after this many poses (default: run until interrupted)")
    add_duration(parser, "exit after S seconds (default: run until interrupted)")
    parser.add_argument("--wait", type=number(0.0), default=30.0, metavar="S",
                        help="keep trying to reach the daemon for this long before giving up "
                             "with exit 69 (default 30; 0: one try)")
    tls = parser.add_argument_group("TLS and authentication (as the daemon's [zenoh] table)")
    tls.add_argument("--tls-ca", default="", metavar="PEM",
                     help="CA that signed the daemon's (or router's) certificate")
    tls.add_argument("--tls-cert", default="", metavar="PEM",
                     help="this listener's certificate, for a daemon that wants mutual TLS")
    tls.add_argument("--tls-key", default="", metavar="PEM", help="its private key")
    tls.add_argument("--user", default="", help="user name for zenoh user/password auth")
    tls.add_argument("--password-file", default="", metavar="FILE",
                     help="file whose first line is that user's password")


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

    from daemon.config import ZenohAuth, ZenohSection, ZenohTls
    from daemon.schema import SchemaError
    from daemon.zenoh_config import check_zenoh, check_zenoh_files
    from daemon.zenoh_io import open_configured

    endpoints = args.connect or ["tcp/127.0.0.1:7447"]
    table = ZenohSection(
        mode=args.zenoh_mode, listen=[], connect=endpoints, prefix=args.prefix.rstrip("/"),
        tls=ZenohTls(root_ca_certificate=args.tls_ca, certificate=args.tls_cert,
                     private_key=args.tls_key, mutual=bool(args.tls_cert)),
        auth=ZenohAuth(user=args.user, password_file=args.password_file))
    try:
        check_zenoh(table)
        check_zenoh_files(table)
    except SchemaError as exc:
        names = {"connect": "--connect", "prefix": "--prefix", "tls": "--tls-*",
                 "auth": "--user/--password-file"}
        option = names.get(exc.key.split(".")[1].split("[")[0], exc.key)
        raise UsageError(f"{option}: {exc.rule}") from None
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

    # The daemon may not be up yet (a consumer started with it, or before it): retry.
    deadline = time.monotonic() + max(0.0, args.wait)
    waiting = False
    while True:
        try:
            session = open_configured(table, with_access=False)
            break
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                print(f"aided-ins listen: cannot reach {', '.join(endpoints)}"
                      f"{f' within {args.wait:g} s' if args.wait > 0 else ''}: "
                      f"{str(exc).split(' at /')[0]}", file=sys.stderr)
                return EX_UNAVAILABLE
            if not waiting:
                print(f"waiting up to {args.wait:g} s for {', '.join(endpoints)}",
                      file=sys.stderr, flush=True)
                waiting = True
            time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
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
