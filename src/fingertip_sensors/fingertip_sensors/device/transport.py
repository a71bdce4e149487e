"""Byte links to a sensor: a serial port through pyserial, or a UDP stream.

A transport is opened, read until it fails, and closed; any failure is a ``TransportError`` so that
the driver can treat an unplugged adapter, a vanished device node and a closed socket alike.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
from typing import Protocol

import serial


class TransportError(OSError):
    """The link could not be opened or broke; the message says which link and why."""


class Transport(Protocol):
    description: str

    def open(self) -> None: ...

    def read(self) -> bytes:
        """Bytes now available, waiting at most the transport's read timeout; b'' on timeout."""
        ...

    def close(self) -> None: ...


class SerialTransport:
    """A serial port (a USB adapter, a UART, or a pseudo-terminal) through pyserial, 8N1, no flow control."""

    def __init__(self, port: str, baud_rate: int, read_timeout_s: float) -> None:
        self.description = f"serial {port} @ {baud_rate} Bd"
        self._port = port
        self._baud = baud_rate
        self._timeout = read_timeout_s
        self._timeout_ms = 1000.0 * read_timeout_s
        self._serial: serial.Serial | None = None
        self._fd = -1
        self._poll: select.poll | None = None

    def open(self) -> None:
        try:
            link = serial.Serial(self._port, self._baud, timeout=self._timeout, exclusive=True)
            # Bytes queued while nobody listened are stale; their receive time would lie.
            link.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as error:
            raise TransportError(f"cannot open {self.description}: {error}") from error
        self._serial = link
        # pyserial opened and configured the port; the hot path waits on its descriptor directly,
        # through a poll object registered once (select would build and scan fd lists per call).
        self._fd = link.fileno()
        self._poll = select.poll()
        self._poll.register(self._fd, select.POLLIN)

    def read(self) -> bytes:
        poll = self._poll
        if poll is None:
            raise TransportError(f"{self.description} is not open")
        # One poll and one read per wake-up, and whatever is queued (a whole frame or more) comes
        # back at once instead of waiting for a fixed size (that would add latency). A hang-up is
        # reported by poll whatever was registered, and the read then fails or returns nothing.
        try:
            if not poll.poll(self._timeout_ms):
                return b""
            data = os.read(self._fd, 65536)
        except OSError as error:
            raise TransportError(f"{self.description} failed: {error}") from error
        if not data:
            # Readable but empty: the other end hung up (an unplugged USB adapter, a closed pty).
            raise TransportError(f"{self.description} failed: device disconnected (end of file)")
        return data

    def close(self) -> None:
        link, self._serial = self._serial, None
        self._poll, self._fd = None, -1
        if link is not None:
            # The device may be gone already; there is nothing left to release then.
            with contextlib.suppress(serial.SerialException, OSError):
                link.close()


class UdpTransport:
    """Datagrams to a local UDP port; each datagram carries one or more whole frames."""

    def __init__(self, host: str, port: int, read_timeout_s: float) -> None:
        self.description = f"udp {host}:{port}"
        self._address = (host, port)
        self._timeout = read_timeout_s
        self._socket: socket.socket | None = None

    def open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(self._address)
            sock.settimeout(self._timeout)
        except OSError as error:
            sock.close()
            raise TransportError(f"cannot open {self.description}: {error}") from error
        self._socket = sock

    def read(self) -> bytes:
        sock = self._socket
        if sock is None:
            raise TransportError(f"{self.description} is not open")
        try:
            return sock.recv(65536)
        except TimeoutError:
            return b""
        except OSError as error:
            raise TransportError(f"{self.description} failed: {error}") from error

    def close(self) -> None:
        sock, self._socket = self._socket, None
        if sock is not None:
            sock.close()
