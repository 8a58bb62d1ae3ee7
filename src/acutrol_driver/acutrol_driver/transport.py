"""The byte framing of the link to the ACUTROL3000, over pyvisa (one class, no ACL).

ASSUMED framing: line-terminated text, one program message per line ending in "\\n", one
reply line per message that holds a query (none for plain commands), as over GPIB. The
manuals say that on non-GPIB interfaces every command gets a reply carrying an error code
and a message length, but give no byte layout: a real controller's TCP framing replaces
this class, nothing else.

Resources: `TCPIP0::<host>::9878::SOCKET` (pyvisa-py's socket session) or `GPIB0::<n>::INSTR`
where a GPIB library (linux-gpib / gpib-ctypes) is present. Every pyvisa or socket error and
every timeout becomes one TransportError naming the resource and the cause; after one the
link is closed, since a late reply would otherwise be read as the answer to the next query.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import threading
from typing import Any

import pyvisa
from pyvisa import constants

TERMINATION = "\n"  # ASSUMED: line-terminated text framing (GPIB-like); "\r\n" replies accepted


class TransportError(Exception):
    """The link failed: not open, refused, closed by the peer, or no reply in time."""

    def __init__(self, resource: str, cause: str, timeout: bool = False) -> None:
        super().__init__(f"{resource}: {cause}")
        self.resource, self.cause, self.timeout = resource, cause, timeout


class Transport:
    """One pyvisa resource with ACL framing: write(command), query(message) -> reply line."""

    def __init__(self, resource: str, timeout_s: float, backend: str = "@py") -> None:
        self.resource = resource
        self.timeout_s = timeout_s
        self.backend = backend
        self._rm: Any = None
        self._res: Any = None
        self._lock = threading.Lock()

    @property
    def is_open(self) -> bool:
        return self._res is not None

    def open(self) -> None:
        """Open the resource (closing a previous one); TransportError if it cannot."""
        self.close()
        ms = max(1, round(self.timeout_s * 1000))
        try:
            if self._rm is None:  # never closed: pyvisa-py's sessions are shared per process
                self._rm = pyvisa.ResourceManager(self.backend)
            self._res = self._rm.open_resource(
                self.resource, read_termination=TERMINATION, write_termination=TERMINATION,
                timeout=ms, open_timeout=ms)
        except Exception as exc:  # noqa: BLE001 (pyvisa-py raises bare Exception on connect)
            self._res = None
            raise TransportError(self.resource, f"cannot open: {_describe(exc)}") from exc
        sock = self._socket()
        if sock is not None:  # pyvisa-py reports a failed non-blocking connect as success
            code = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            try:
                sock.getpeername()
            except OSError as exc:
                code = code or exc.errno or errno.ENOTCONN
            if code:
                self.close()
                raise TransportError(self.resource, f"cannot open: {os.strerror(code)} "
                                     f"({errno.errorcode.get(code, code)})")
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def close(self) -> None:
        res, self._res = self._res, None
        if res is not None:
            try:
                res.close()
            except Exception:  # noqa: BLE001, S110 (closing a broken link: nothing to add)
                pass

    def write(self, message: str) -> None:
        """Send one program message that has no reply."""
        with self._lock:
            self._check()
            try:
                self._res.write(message)
            except Exception as exc:  # noqa: BLE001
                raise self._fail(exc, message) from exc

    def query(self, message: str) -> str:
        """Send one program message holding queries; its reply line without the terminator."""
        with self._lock:
            self._check()
            try:
                return self._res.query(message).rstrip("\r\n")
            except Exception as exc:  # noqa: BLE001
                raise self._fail(exc, message) from exc

    def _check(self) -> None:
        if self._res is None:
            raise TransportError(self.resource, "not connected")
        if self._peer_closed():
            self.close()
            raise TransportError(self.resource, "connection closed by the controller")

    def _fail(self, exc: Exception, message: str) -> TransportError:
        self.close()
        timeout = constants.StatusCode.error_timeout
        if isinstance(exc, pyvisa.VisaIOError) and exc.error_code == timeout:
            return TransportError(self.resource, f"no reply to {message!r} within "
                                  f"{self.timeout_s:g} s (timeout)", timeout=True)
        return TransportError(self.resource, f"{message!r} failed: {_describe(exc)}")

    def _socket(self) -> socket.socket | None:
        """The TCP socket under a pyvisa-py SOCKET session (None for other sessions)."""
        try:
            session = self._res.visalib.sessions.get(self._res.session)
        except Exception:  # noqa: BLE001 (another backend, or a closed session)
            return None
        sock = getattr(session, "interface", None)
        return sock if isinstance(sock, socket.socket) else None

    def _peer_closed(self) -> bool:
        """Whether the peer has closed the socket: nothing is ever left unread between
        messages, so a readable socket before a write is an end of stream. Without this
        pyvisa-py would wait a whole timeout on the closed stream."""
        sock = self._socket()
        if sock is None:
            return False
        try:
            readable, _, _ = select.select([sock], [], [], 0)
            return bool(readable) and sock.recv(1, socket.MSG_PEEK) == b""
        except OSError:
            return True


def _describe(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text if isinstance(exc, pyvisa.Error) else f"{type(exc).__name__}: {text}"
