"""UDP datagrams between the controller and the robot: addresses, a non-blocking endpoint.

An address is ``HOST:PORT`` or ``udp://HOST:PORT`` (:func:`parse_address`; port 0 at a bind lets the
system choose). :class:`UdpEndpoint` binds one socket, sends to one peer and drains what arrived
without blocking. Sending never raises: a datagram the system refuses is counted
(``send_errors``), as the wire would lose it.
"""

from __future__ import annotations

import select
import socket

MAX_DATAGRAM = 2048
"""Bytes read per datagram: larger than any frame, so that an oversized one arrives whole and is
rejected by length."""


class AddressError(ValueError):
    """An address that is not ``HOST:PORT`` or ``udp://HOST:PORT`` with a port in [0, 65535]."""


def parse_address(text: str, *, allow_port_zero: bool = False) -> tuple[str, int]:
    """``(host, port)`` of ``HOST:PORT`` or ``udp://HOST:PORT``.

    Raises:
        AddressError: another scheme, no host, a port that is not an integer in [1, 65535]
            ([0, 65535] with ``allow_port_zero``).
    """
    if not isinstance(text, str):
        raise AddressError(f"an address must be a string HOST:PORT, got {text!r}")
    rest = text
    if "://" in rest:
        scheme, rest = rest.split("://", 1)
        if scheme != "udp":
            raise AddressError(f"only udp:// addresses are supported, got {text!r}")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise AddressError(f"an address must be HOST:PORT (e.g. 127.0.0.1:9000), got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise AddressError(f"the port of {text!r} must be an integer") from None
    low = 0 if allow_port_zero else 1
    if not low <= port <= 65535:
        raise AddressError(f"the port of {text!r} must be in [{low}, 65535]")
    return host.strip("[]"), port


class UdpEndpoint:
    """One UDP socket, bound to ``bind``, sending to ``peer``.

    Args:
        bind: (host, port) to receive on (port 0: any free port; see :attr:`address`).
        peer: (host, port) to send to; None until :meth:`connect_to`.

    Attributes:
        counters: ``sent``, ``received``, ``send_errors``.
    """

    def __init__(self, bind: tuple[str, int], peer: tuple[str, int] | None = None) -> None:
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._socket.bind(bind)
        except OSError:
            self._socket.close()
            raise
        self._socket.setblocking(False)
        self.peer = peer
        self.counters = {"sent": 0, "received": 0, "send_errors": 0}

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) this endpoint receives on."""
        return self._socket.getsockname()

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select``)."""
        return self._socket.fileno()

    def connect_to(self, peer: tuple[str, int]) -> None:
        """Send to ``peer`` from now on."""
        self.peer = peer

    def send(self, data: bytes) -> bool:
        """Send one datagram to the peer; False (counted) if there is no peer or the system refused."""
        if self.peer is None:
            self.counters["send_errors"] += 1
            return False
        try:
            self._socket.sendto(data, self.peer)
        except OSError:
            self.counters["send_errors"] += 1
            return False
        self.counters["sent"] += 1
        return True

    def receive_all(self) -> list[bytes]:
        """Every datagram that arrived since the last call, oldest first (never blocks)."""
        datagrams = []
        while True:
            try:
                data = self._socket.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. an ICMP error reported on the socket: the datagram is lost
                continue
            datagrams.append(data)
        self.counters["received"] += len(datagrams)
        return datagrams

    def wait(self, timeout_s: float) -> bool:
        """Block until a datagram can be read or ``timeout_s`` passed; whether one can be read."""
        readable, _, _ = select.select([self], [], [], max(timeout_s, 0.0))
        return bool(readable)

    def close(self) -> None:
        """Close the socket."""
        self._socket.close()

    def __enter__(self) -> UdpEndpoint:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
