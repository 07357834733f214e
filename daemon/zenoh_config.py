"""The ``[zenoh]`` table: its rules, the files it names, and the zenoh configuration it becomes.

Security is configured as validated sections of the daemon's own TOML (``zenoh.tls``,
``zenoh.auth``, ``zenoh.access``), not as a path to a zenoh configuration file: one file, one
``check-config`` that names the key of any mistake, and access rules the daemon derives from
its own keys (they follow ``zenoh.prefix``), so "only the daemon publishes the pose" cannot be
forgotten or mistyped in a hand-written rule list. :func:`session_settings` turns the table into
zenoh configuration entries (JSON values by zenoh path); nothing here opens a session.
"""

from __future__ import annotations

import ipaddress
import re
import socket
import ssl
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from daemon.config import (
    ZenohAccess,
    ZenohAuth,
    ZenohRos2,
    ZenohSection,
    ZenohTls,
    read_small_file,
)
from daemon.schema import SchemaError
from daemon.textfile import TextFileError, decode
from daemon.zenoh_names import TLS_PROTOCOLS, Endpoint, check_key, parse_endpoint

# The daemon's keys under the prefix (DESIGN section 5).
POSE, STATUS, ALIVE, SET_POSE = "pose", "status", "alive", "set_pose"


def _endpoints(z: ZenohSection) -> tuple[list[Endpoint], list[Endpoint]]:
    out: dict[str, list[Endpoint]] = {"listen": [], "connect": []}
    for name, values in (("listen", z.listen), ("connect", z.connect)):
        for i, value in enumerate(values):
            try:
                out[name].append(parse_endpoint(value, listen=name == "listen"))
            except ValueError as exc:
                raise SchemaError(f"zenoh.{name}[{i}]", f"{value!r}: {exc}") from None
    _distinct_listeners(out["listen"])
    return out["listen"], out["connect"]


def _distinct_listeners(listen: list[Endpoint]) -> None:
    """Two listeners on one port of one address (or one of them on every address) cannot
    both bind: ``run`` would exit 69 and the unit restart it for ever."""
    for i, a in enumerate(listen):
        for j, b in enumerate(listen[:i]):
            same_transport = (a.protocol in ("udp", "quic")) == (b.protocol in ("udp", "quic"))
            if not a.host or not b.host or a.port == 0 or a.port != b.port or not same_transport:
                continue
            ia, ib = a.ip, b.ip
            overlap = (a.host == b.host or (ia is not None and ia.is_unspecified)
                       or (ib is not None and ib.is_unspecified))
            if overlap:
                raise SchemaError(f"zenoh.listen[{i}]",
                                  f"{a.protocol}/{a.address} takes the port of zenoh.listen"
                                  f"[{j}] ({b.protocol}/{b.address}): only one can bind it")


_ROS_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def ros2_key(r: ZenohRos2, topic: str) -> str:
    """The zenoh key zenoh-bridge-ros2dds uses for a ROS 2 topic: the name without its leading
    slash, under the bridge's namespace."""
    parts = [p for p in (*r.namespace.split("/"), *topic.split("/")) if p]
    return "/".join(parts)


def ros2_keys(z: ZenohSection) -> list[str]:
    """The keys the daemon publishes ROS 2 messages on (none when [zenoh.ros2] is off)."""
    r = z.ros2
    return [ros2_key(r, r.odom_topic), ros2_key(r, r.tf_topic)] if r.enabled else []


def _check_ros_name(key: str, name: str, *, absolute: bool) -> None:
    """A ROS 2 name: tokens of letters, digits and underscores (not starting with a digit)."""
    body = name[1:] if absolute else name.strip("/")
    if absolute and not name.startswith("/"):
        raise SchemaError(key, f"{name!r} must be an absolute ROS topic name (start with /)")
    if name.endswith("/") or not all(_ROS_NAME.fullmatch(t) for t in body.split("/")):
        raise SchemaError(key, f"{name!r} is not a ROS 2 name (tokens of letters, digits and "
                          "_ separated by /, none starting with a digit)")


def _check_ros2(z: ZenohSection) -> None:
    r = z.ros2
    if r.namespace:
        _check_ros_name("zenoh.ros2.namespace", r.namespace, absolute=False)
    for name in ("odom_topic", "tf_topic"):
        _check_ros_name(f"zenoh.ros2.{name}", getattr(r, name), absolute=True)
    frames = [r.map_frame, r.odom_frame, r.base_frame, r.imu_frame]
    for name, value in zip(("map_frame", "odom_frame", "base_frame", "imu_frame"), frames,
                           strict=True):
        _check_ros_name(f"zenoh.ros2.{name}", value, absolute=False)
    if len(set(frames)) != len(frames):
        raise SchemaError("zenoh.ros2", f"the frame names must differ, got {frames}")
    if not r.enabled:
        return
    own = [f"{z.prefix}/{k}" for k in (POSE, STATUS, ALIVE, SET_POSE)]
    keys = ros2_keys(z)
    for name, key in zip(("odom_topic", "tf_topic"), keys, strict=True):
        try:
            check_key(key)
        except ValueError as exc:
            raise SchemaError(f"zenoh.ros2.{name}", str(exc)) from None
        if key in own:
            raise SchemaError(f"zenoh.ros2.{name}", f"its key {key!r} is one of the daemon's "
                              "own keys")
    if keys[0] == keys[1]:
        raise SchemaError("zenoh.ros2.tf_topic", "must differ from odom_topic")


def _check_keys(z: ZenohSection) -> None:
    try:
        check_key(z.prefix)
    except ValueError as exc:
        raise SchemaError("zenoh.prefix", str(exc)) from None
    _check_ros2(z)


def _check_tls(tls: ZenohTls, listen: list[Endpoint], connect: list[Endpoint]) -> None:
    if bool(tls.certificate) != bool(tls.private_key):
        missing = "private_key" if tls.certificate else "certificate"
        raise SchemaError(f"zenoh.tls.{missing}", "zenoh.tls.certificate and "
                          "zenoh.tls.private_key go together")
    tls_listen = [e for e in listen if e.protocol in TLS_PROTOCOLS]
    tls_connect = [e for e in connect if e.protocol in TLS_PROTOCOLS]
    if tls_listen and not tls.certificate:
        raise SchemaError("zenoh.tls.certificate", f"listening on {tls_listen[0].protocol}/"
                          f"{tls_listen[0].address} needs this daemon's certificate and key")
    if tls_connect and not tls.root_ca_certificate:
        raise SchemaError("zenoh.tls.root_ca_certificate", f"connecting to "
                          f"{tls_connect[0].protocol}/{tls_connect[0].address} needs the CA "
                          "that signed the router's certificate")
    if tls.mutual:
        if not (tls.root_ca_certificate and tls.certificate):
            raise SchemaError("zenoh.tls.mutual", "mutual TLS needs zenoh.tls."
                              "root_ca_certificate, certificate and private_key")
        if not (tls_listen or tls_connect):
            raise SchemaError("zenoh.tls.mutual", "no tls/ or quic/ endpoint to apply it to")


def _check_access(z: ZenohSection, listen: list[Endpoint]) -> None:
    a: ZenohAccess = z.access
    for name in ("set_pose_cert_common_names", "set_pose_usernames"):
        for i, value in enumerate(getattr(a, name)):
            if not value:
                raise SchemaError(f"zenoh.access.{name}[{i}]", "must not be empty")
    if not a.enabled:
        if a.set_pose_cert_common_names or a.set_pose_usernames:
            raise SchemaError("zenoh.access.enabled", "subjects are listed but access "
                              "control is off: set enabled = true (or remove the lists)")
        return
    if z.mode == "client":
        raise SchemaError("zenoh.access.enabled", "in client mode every message comes "
                          "through the router: configure access control on the router")
    if a.set_pose_cert_common_names:
        plain = [e for e in listen if e.protocol not in TLS_PROTOCOLS]
        if not z.tls.mutual or plain:
            where = (f"zenoh.listen has {plain[0].protocol}/{plain[0].address}" if plain
                     else "zenoh.tls.mutual is false")
            raise SchemaError("zenoh.access.set_pose_cert_common_names", "common names are "
                              f"only known over mutual TLS, and {where}")
    if a.set_pose_usernames and not z.auth.dictionary_file:
        raise SchemaError("zenoh.access.set_pose_usernames",
                          "user names need zenoh.auth.dictionary_file")


def multicast_interface(z: ZenohSection, listen: list[Endpoint]) -> str:
    """The interface multicast scouting is bound to: configured, or the listen address."""
    if z.multicast_interface:
        return z.multicast_interface
    for e in listen:
        if e.ip is not None and not e.ip.is_unspecified:
            return str(e.ip)
        if e.interface:
            return e.interface
    raise SchemaError("zenoh.multicast_interface", "multicast scouting needs an interface: "
                      "name one here, or listen on a specific address (not 0.0.0.0 or [::])")


def scouting_unavailable(z: ZenohSection) -> str | None:
    """Why multicast scouting cannot use its interface on this host, or None. Valid in the
    configuration but absent here (zenoh would scout on nothing, silently): exit 69, as for
    an endpoint's address that is not on this host."""
    if not z.multicast_scouting:
        return None
    listen = [parse_endpoint(e, listen=True) for e in z.listen] if z.mode == "peer" else []
    name = multicast_interface(z, listen) if z.mode == "peer" else z.multicast_interface
    if not name:
        return None
    key = "zenoh.multicast_interface" if z.multicast_interface else "zenoh.listen"
    try:
        ip = ipaddress.ip_address(name)
    except ValueError:
        names = sorted(n for _, n in socket.if_nameindex())
        if name in names:
            return None
        return (f"{key}: multicast scouting on {name!r}: no such network interface here "
                f"(this host has {', '.join(names)})")
    family = socket.AF_INET6 if ip.version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((str(ip), 0))
        except OSError as exc:
            return f"{key}: multicast scouting on {name}: not an address of this host ({exc})"
    return None


def check_zenoh(z: ZenohSection) -> None:
    """Every rule of the table that needs no file; raises SchemaError naming the key."""
    listen, connect = _endpoints(z)
    if z.mode == "client" and not connect:
        raise SchemaError("zenoh.connect", "client mode needs at least one router endpoint")
    if z.mode == "peer" and not (listen or connect):
        raise SchemaError("zenoh.listen", "a peer needs an endpoint to listen on (or "
                          "zenoh.connect): nobody could reach it")
    _check_keys(z)
    _check_tls(z.tls, listen if z.mode == "peer" else [], connect)
    auth: ZenohAuth = z.auth
    if bool(auth.user) != bool(auth.password_file):
        missing = "password_file" if auth.user else "user"
        raise SchemaError(f"zenoh.auth.{missing}", "zenoh.auth.user and password_file go "
                          "together")
    _check_access(z, listen)
    if z.multicast_scouting and z.mode == "peer":
        multicast_interface(z, listen)


def _no_password(*_: Any) -> bytes:
    raise ValueError("an encrypted private key (zenoh reads only unencrypted PEM keys)")


def _ssl_check(key: str, action: Callable[[], None]) -> None:
    try:
        action()
    except (ssl.SSLError, ValueError, OSError) as exc:
        raise SchemaError(key, f"rejected by the TLS library: {exc}") from None


def _password(z: ZenohSection) -> str:
    key = "zenoh.auth.password_file"
    path = z.auth.password_file
    try:
        text = decode(Path(path), read_small_file(key, path))
    except TextFileError as exc:
        raise SchemaError(key, str(exc)) from None
    password = text.splitlines()[0] if text else ""
    if not password:
        raise SchemaError(key, f"{path}: the first line (the password) is empty")
    return password


def check_zenoh_files(z: ZenohSection) -> None:
    """The certificates, keys and password files exist, are small and parse."""
    tls = z.tls
    if tls.root_ca_certificate:
        read_small_file("zenoh.tls.root_ca_certificate", tls.root_ca_certificate)
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
        _ssl_check("zenoh.tls.root_ca_certificate",
                   lambda: ctx.load_verify_locations(cafile=tls.root_ca_certificate))
    if tls.certificate:
        read_small_file("zenoh.tls.certificate", tls.certificate)
        read_small_file("zenoh.tls.private_key", tls.private_key)
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        _ssl_check("zenoh.tls.private_key", lambda: ctx.load_cert_chain(
            tls.certificate, tls.private_key, password=_no_password))
    if z.auth.password_file:
        _password(z)
    if z.auth.dictionary_file:
        key = "zenoh.auth.dictionary_file"
        path = Path(z.auth.dictionary_file)
        try:
            text = decode(path, read_small_file(key, str(path)))
        except TextFileError as exc:
            raise SchemaError(key, str(exc)) from None
        users = 0
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            user, sep, password = line.partition(":")
            if not (sep and user and password):
                raise SchemaError(key, f"{path}:{number}: expected user:password")
            users += 1
        if not users:
            raise SchemaError(key, f"{path}: no user:password line (nobody could connect)")


def access_control(prefix: str, ros2_keys: Sequence[str], access: ZenohAccess
                   ) -> dict[str, Any]:
    """Zenoh access-control rules for the daemon's keys (zenoh's ``access_control`` section).

    Deny by default; allow the daemon's own publications, everyone's reading, and ``set_pose``
    from the listed subjects only. Zenoh applies these to messages from other sessions, so a
    put on ``pose`` by anyone else is dropped on arrival and never reaches a subscriber.
    """
    def k(name: str) -> str:
        return f"{prefix}/{name}"

    published = [k(POSE), k(STATUS), *ros2_keys]
    rules: list[dict[str, Any]] = [
        {"id": "daemon-publishes", "permission": "allow", "flows": ["egress"],
         "messages": ["put"], "key_exprs": published},
        {"id": "daemon-answers", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_queryable", "reply"], "key_exprs": [k(STATUS)]},
        {"id": "daemon-alive", "permission": "allow", "flows": ["egress"],
         "messages": ["liveliness_token"], "key_exprs": [k(ALIVE)]},
        {"id": "daemon-listens", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_subscriber"], "key_exprs": [k(SET_POSE)]},
        {"id": "anyone-subscribes", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber"], "key_exprs": [k("**"), *published]},
        {"id": "anyone-queries", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [k(STATUS)]},
        {"id": "anyone-watches-alive", "permission": "allow", "flows": ["ingress"],
         "messages": ["liveliness_query", "declare_liveliness_subscriber"],
         "key_exprs": [k(ALIVE), k("**")]},
    ]
    subjects: list[dict[str, Any]] = [{"id": "anyone"}]
    policies: list[dict[str, Any]] = [
        {"id": "everyone", "subjects": ["anyone"],
         "rules": [r["id"] for r in rules]},
    ]
    # Two subjects, not one with both lists: zenoh ANDs the lists of one subject.
    authorised = []
    if access.set_pose_cert_common_names:
        subjects.append({"id": "set-pose-certificates",
                         "cert_common_names": list(access.set_pose_cert_common_names)})
        authorised.append("set-pose-certificates")
    if access.set_pose_usernames:
        subjects.append({"id": "set-pose-users", "usernames": list(access.set_pose_usernames)})
        authorised.append("set-pose-users")
    if authorised:
        rules.append({"id": "set-pose", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": [k(SET_POSE)]})
        policies.append({"id": "set-pose", "subjects": authorised, "rules": ["set-pose"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def session_settings(z: ZenohSection, *, with_access: bool = True) -> Mapping[str, Any]:
    """Zenoh configuration entries (path -> JSON value) beyond mode and endpoints.

    Reads the password file (the only secret zenoh takes by value). ``with_access`` False
    leaves the daemon's access rules out (for a consumer such as ``aided-ins listen``).
    """
    out: dict[str, Any] = {}
    listen = [parse_endpoint(e, listen=True) for e in z.listen] if z.mode == "peer" else []
    if z.multicast_scouting:
        if z.mode == "peer":
            out["scouting/multicast/interface"] = multicast_interface(z, listen)
        elif z.multicast_interface:
            out["scouting/multicast/interface"] = z.multicast_interface
    tls = z.tls
    entries = {"root_ca_certificate": tls.root_ca_certificate,
               "listen_certificate": tls.certificate, "listen_private_key": tls.private_key,
               "connect_certificate": tls.certificate, "connect_private_key": tls.private_key}
    present = {name: value for name, value in entries.items() if value}
    if present:
        out["transport/link/tls"] = {**present, "enable_mtls": tls.mutual,
                                     "verify_name_on_connect": tls.verify_name_on_connect}
    auth = z.auth
    usrpwd: dict[str, str] = {}
    if auth.user:
        usrpwd = {"user": auth.user, "password": _password(z)}
    if auth.dictionary_file:
        usrpwd["dictionary_file"] = auth.dictionary_file
    if usrpwd:
        out["transport/auth/usrpwd"] = usrpwd
    if with_access and z.access.enabled:
        out["access_control"] = access_control(z.prefix, ros2_keys(z), z.access)
    return out
