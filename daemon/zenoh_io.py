"""The daemon on zenoh: session, publishers, liveliness, status queryable, ``set_pose``.

The daemon is a *peer* listening on the configured endpoints (``tcp/127.0.0.1:7447`` by
default), multicast scouting off unless configured, so nothing leaks onto the truck's network by
accident; or a *client* of one or more zenoh routers (many trucks, many consumers). Keys under the
configured prefix (default ``truck/nav``):

- ``<prefix>/pose``: JSON pose at the configured rate (schema in :mod:`daemon.pose_json`)
- ``<prefix>/status``: JSON status, 1 Hz, also answered by a queryable on the same key
- ``<prefix>/alive``: liveliness token, present while the daemon runs
- ``<prefix>/set_pose``: JSON ``{"lat_deg", "lon_deg", "height_m", "heading_deg"}`` (each key
  optional, at least one) sets the initial or a corrected pose
- optionally (``[zenoh.ros2]``) the pose as ROS 2 ``nav_msgs/msg/Odometry`` and the frames as
  ``tf2_msgs/msg/TFMessage``, CDR, on the keys zenoh-bridge-ros2dds uses (``odom``, ``tf``)

Zenoh runs its own threads; the callbacks here only copy data into the daemon's queue, and
``set_pose`` goes through :class:`daemon.messages.SetPoseInbox` first (counted, parsed within a
rate budget, logged as a summary), so a flood costs a counter and not the fusion thread's time.
TLS, authentication and access rules come from the ``[zenoh]`` table
(:mod:`daemon.zenoh_config`); :func:`open_configured` opens a session from it.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import zenoh

from daemon.messages import SetPose, SetPoseInbox

if TYPE_CHECKING:
    from daemon.config import ZenohSection

log = logging.getLogger(__name__)

JSON = "application/json"
CDR = "application/cdr"


def make_config(mode: str, listen: Sequence[str] = (), connect: Sequence[str] = (),
                multicast_scouting: bool = False,
                settings: Mapping[str, Any] | None = None) -> zenoh.Config:
    """A zenoh configuration for ``mode`` peer, client or router with explicit endpoints;
    ``settings`` adds entries by zenoh path (TLS, authentication, access control, scouting
    interface: see :func:`daemon.zenoh_config.session_settings`)."""
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode must be peer, client or router, got {mode!r}")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    # Listening is a peer's or router's job; a client only connects.
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen) if mode != "client" else []))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    for path, value in (settings or {}).items():
        cfg.insert_json5(path, json.dumps(value))
    return cfg


def open_session(mode: str, listen: Sequence[str] = (), connect: Sequence[str] = (),
                 multicast_scouting: bool = False,
                 settings: Mapping[str, Any] | None = None) -> zenoh.Session:
    return zenoh.open(make_config(mode, listen, connect, multicast_scouting, settings))


def open_configured(z: ZenohSection, *, with_access: bool = True) -> zenoh.Session:
    """A session as the ``[zenoh]`` table says (validated by ``daemon.config`` first)."""
    from daemon.zenoh_config import session_settings

    return open_session(z.mode, z.listen, z.connect, z.multicast_scouting,
                        session_settings(z, with_access=with_access))


class NavZenoh:
    """The daemon's zenoh face. ``status_json`` is called from zenoh's thread for queries."""

    def __init__(self, session: zenoh.Session, prefix: str,
                 status_json: Callable[[], bytes],
                 on_set_pose: Callable[[SetPose], None],
                 ros2_keys: Sequence[str] = ()) -> None:
        self.session = session
        self.prefix = prefix.rstrip("/")
        self._status_json = status_json
        self._on_set_pose = on_set_pose
        self.set_pose_inbox = SetPoseInbox()
        # Poses are dropped rather than queued when a link is congested: a late pose is useless.
        self._pose = session.declare_publisher(
            f"{self.prefix}/pose", encoding=zenoh.Encoding(JSON),
            congestion_control=zenoh.CongestionControl.DROP, express=True)
        self._status = session.declare_publisher(
            f"{self.prefix}/status", encoding=zenoh.Encoding(JSON))
        # ROS 2 (zenoh-bridge-ros2dds): odometry and tf, in that order, when configured.
        self._ros2 = [session.declare_publisher(
            key, encoding=zenoh.Encoding(CDR),
            congestion_control=zenoh.CongestionControl.DROP, express=True)
            for key in ros2_keys]
        self._token = session.liveliness().declare_token(f"{self.prefix}/alive")
        self._queryable = session.declare_queryable(f"{self.prefix}/status", self._on_query)
        self._set_pose_sub = session.declare_subscriber(f"{self.prefix}/set_pose",
                                                        self._on_set_pose_sample)

    def publish_pose(self, payload: bytes) -> None:
        self._pose.put(payload)

    def publish_ros2(self, odometry: bytes, tf: bytes) -> None:
        if self._ros2:
            self._ros2[0].put(odometry)
            self._ros2[1].put(tf)

    def publish_status(self, payload: bytes) -> None:
        self._status.put(payload)

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(f"{self.prefix}/status", self._status_json(),
                        encoding=zenoh.Encoding(JSON))
        except Exception:  # zenoh swallows callback errors; say what went wrong
            log.exception("status query failed")

    @property
    def set_pose_rejected(self) -> int:
        c = self.set_pose_inbox.counters
        return c.rejected + c.rate_limited

    def _on_set_pose_sample(self, sample: zenoh.Sample) -> None:
        # zenoh's callback thread: this runs once per message, a flood included, so it only
        # counts, and parses what the inbox's rate budget admits (cheap, no log line each).
        now = time.monotonic()
        request = self.set_pose_inbox.offer(sample.payload.to_bytes(), now)
        if request is None:
            self.log_rejections(now)
            return
        log.info("set_pose received: %s", request)
        self._on_set_pose(request)

    def log_rejections(self, now: float) -> None:
        """One line about rejected set_pose messages, at most once per period; the status
        thread calls it too, so the last of a flood is reported when the flood stops."""
        line = self.set_pose_inbox.take_log(now)
        if line is not None:
            log.warning("%s", line)

    def close(self) -> None:
        entities: list[Any] = [self._set_pose_sub, self._queryable, self._token, self._pose,
                               self._status, *self._ros2]
        for entity in entities:
            if entity is not None:
                try:
                    entity.undeclare()
                except Exception as exc:  # already closed with the session
                    log.debug("undeclare: %s", exc)


def status_from_reply(replies: Any) -> dict[str, Any] | None:
    """The first good status reply of a ``session.get`` as a dict, or None."""
    for reply in replies:
        if reply.ok is not None:
            obj = json.loads(reply.ok.payload.to_bytes())
            return obj if isinstance(obj, dict) else None
    return None
