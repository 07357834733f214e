"""Zenoh endpoints and key expressions, checked before a session is opened.

Zenoh parses an endpoint's shape (``<protocol>/<address>[?<metadata>][#<config>]``) when the
configuration is built, and a key expression when ``zenoh.KeyExpr`` is made; both are used
here, so the rules are zenoh's own. What zenoh checks only when a session opens (the protocol,
the port, the host's syntax, TLS needing certificates) is checked here too, so that
``check-config`` rejects what ``run`` would, and exit 69 is left for an endpoint that is valid
but unavailable (an address not on this host yet, a router not up, a name that does not
resolve). Errors are ``ValueError`` with the reason; the caller adds the key.
"""

from __future__ import annotations

import ipaddress
import json
import re
from dataclasses import dataclass

# Unicast link protocols of the zenoh build the project installs (eclipse-zenoh's wheel);
# others (vsock, serial, ...) parse but fail at open with "Unicast not supported".
PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")
IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
TLS_PROTOCOLS = ("tls", "quic")
_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")
_IFACE = re.compile(r"[A-Za-z0-9_.:-]{1,15}")


@dataclass(slots=True, frozen=True)
class Endpoint:
    """A parsed endpoint; ``host`` is "" for a unix socket (its path is ``address``)."""

    protocol: str
    address: str
    host: str
    port: int
    interface: str  # the ``#iface=`` config, or ""

    @property
    def ip(self) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
        try:
            return ipaddress.ip_address(self.host)
        except ValueError:
            return None


def _zenoh_parses(endpoint: str) -> None:
    import zenoh

    try:
        zenoh.Config().insert_json5("connect/endpoints", json.dumps([endpoint]))
    except zenoh.ZError as exc:
        text = str(exc)
        # zenoh's message carries its source location; keep the reason only.
        match = re.search(r'msg: "(.*?)(?: at /[^"]*)?"', text)
        raise ValueError(match.group(1) if match else text.split(" at /")[0]) from None


def _host(host: str) -> None:
    if host.startswith("["):
        if not host.endswith("]"):
            raise ValueError(f"IPv6 address {host!r} lacks its closing bracket")
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            raise ValueError(f"{host!r} is not an IPv6 address") from None
        return
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            raise ValueError(f"{host!r} is not an IPv4 address") from None
        return
    if ":" in host:
        raise ValueError(f"IPv6 address {host!r} must be in brackets, e.g. [::1]:7447")
    labels = host.rstrip(".").split(".")
    if len(host) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in labels):
        raise ValueError(f"{host!r} is not a host name or an IP address")


def parse_endpoint(endpoint: str, *, listen: bool) -> Endpoint:
    """Check ``endpoint`` as zenoh would when it opens it; port 0 only for ``listen``."""
    _zenoh_parses(endpoint)
    protocol, _, rest = endpoint.partition("/")
    address, _, config = rest.partition("#")
    address = address.partition("?")[0]
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol {protocol!r} is not one of {', '.join(PROTOCOLS)}")
    interface = ""
    for item in filter(None, config.split(";")):
        name, _, value = item.partition("=")
        if name == "iface":
            if not _IFACE.fullmatch(value):
                raise ValueError(f"iface={value!r} is not a network interface name")
            interface = value
    if protocol == "unixsock-stream":
        if not address.startswith("/"):
            raise ValueError(f"unix socket path {address!r} must be absolute")
        return Endpoint(protocol, address, "", 0, interface)
    host, sep, port_text = address.rpartition(":")
    if not sep or not host:
        raise ValueError(f"address {address!r} must be host:port")
    _host(host)
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"port {port_text!r} must be a number from 1 to 65535")
    port = int(port_text)
    if port == 0 and not listen:
        raise ValueError("port 0 (any free port) only makes sense for listening")
    return Endpoint(protocol, address, host.strip("[]"), port, interface)


def check_key(key: str, *, allow_admin: bool = False) -> None:
    """A concrete key (no wildcard) that zenoh accepts and that is already canonical."""
    import zenoh

    try:
        canon = str(zenoh.KeyExpr(key))
    except zenoh.ZError as exc:
        raise ValueError(str(exc).split(" at /")[0]) from None
    if canon != key:
        raise ValueError(f"{key!r} is not in zenoh's canonical form ({canon!r})")
    chunks = key.split("/")
    if any("*" in c for c in chunks):
        raise ValueError(f"{key!r} contains a wildcard; publishing needs a concrete key")
    if not allow_admin and key.startswith("@"):
        raise ValueError(f"{key!r} is in zenoh's reserved admin space (keys starting with @)")
    if any(c != c.strip() or not c for c in chunks):
        raise ValueError(f"{key!r} has a chunk with leading or trailing white space")
