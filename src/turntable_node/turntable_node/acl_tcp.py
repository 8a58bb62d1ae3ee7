"""ACL over TCP for an AclController: an asyncio server on 127.0.0.1 ONLY (the emulator has
no access control), in a daemon thread with its own event loop; several clients; an optional
reply delay (a slow controller) and `freeze(seconds)` (a stuck reply) hold replies, never the
commands. Framing: turntable_node.acl_grammar (TERMINATOR)."""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import math
import os
import threading
import time

from turntable_node.acl_controller import AclController
from turntable_node.acl_grammar import DEFAULT_PORT, HOST, TERMINATOR

_log = logging.getLogger(__name__)


class AclServerError(OSError):
    """The server cannot listen (port busy, no permission) or was used wrongly."""


class AclServer:
    """ACL over TCP on 127.0.0.1 for an AclController, in a daemon thread with its own
    asyncio loop. `start()` binds (port 0 = ephemeral) and returns the port; `stop()` closes
    every connection. Replies go out `reply_delay_s` after their message arrived (a slow
    controller), or later while frozen; the commands always act at arrival."""

    def __init__(self, controller: AclController, host: str = HOST, port: int = DEFAULT_PORT,
                 reply_delay_s: float = 0.0) -> None:
        if host != HOST:
            raise ValueError(f"the ACL emulator listens on {HOST} only (it has no access "
                             f"control), got host {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port = {port!r}: expected an integer in 0..65535 (0 = ephemeral)")
        if not (math.isfinite(reply_delay_s) and reply_delay_s >= 0.0):
            raise ValueError(f"reply_delay_s = {reply_delay_s!r}: expected a finite value >= 0")
        self.controller = controller
        self.requested_port = port
        self.reply_delay_s = float(reply_delay_s)
        self._port: int | None = None
        self._frozen_until = 0.0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: asyncio.base_events.Server | None = None
        self._clients: set[asyncio.Task] = set()
        self._stopping = False

    # --- hooks ------------------------------------------------------------------------------
    @property
    def port(self) -> int | None:
        """The bound port while serving (None before start and after stop)."""
        return self._port

    @property
    def command_counts(self) -> dict[str, int]:
        return self.controller.command_counts

    def trip(self, axis_number: int | None, reason: str) -> None:
        self.controller.trip(axis_number, reason)

    def freeze(self, seconds: float) -> None:
        """Hold every reply until `seconds` from now (a stuck controller); commands still act
        when they arrive, replies keep their order."""
        self._frozen_until = max(self._frozen_until, time.monotonic() + float(seconds))

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> int:
        """Listen; returns the bound port. AclServerError (one clear line) if it cannot."""
        if self._loop is not None:
            raise AclServerError(f"the ACL server is already listening on {HOST}:{self._port}")
        self._stopping = False
        loop = asyncio.new_event_loop()
        thread = threading.Thread(target=loop.run_forever, name="acl-server", daemon=True)
        thread.start()
        self._loop, self._thread = loop, thread
        future = asyncio.run_coroutine_threadsafe(self._listen(), loop)
        try:
            self._server = future.result(timeout=10.0)
        except OSError as exc:
            self._close_loop()
            reason = os.strerror(exc.errno) if exc.errno else str(exc)  # not asyncio's wrap
            hint = " (another server holds it)" if exc.errno == errno.EADDRINUSE else ""
            raise AclServerError(f"cannot listen on {HOST}:{self.requested_port}: "
                                 f"{reason}{hint}") from None
        self._port = self._server.sockets[0].getsockname()[1]
        return self._port

    def stop(self) -> None:
        """Close the listener and every connection, end the thread (idempotent)."""
        if self._loop is None:
            return
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(timeout=5.0)
        self._close_loop()
        self._port = None

    def __enter__(self) -> AclServer:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def _close_loop(self) -> None:
        loop, thread = self._loop, self._thread
        self._loop = self._thread = None
        if loop is None:
            return
        loop.call_soon_threadsafe(loop.stop)
        if thread is not None:
            thread.join(timeout=5.0)
        if not loop.is_running():
            loop.close()

    async def _listen(self) -> asyncio.base_events.Server:
        return await asyncio.start_server(self._client, HOST, self.requested_port)

    async def _shutdown(self) -> None:
        self._stopping = True
        if self._server is not None:
            # Stop accepting first and let accepts in flight make their transports: closing
            # the server between an accept and its transport leaks the socket (Python 3.11).
            loop = asyncio.get_running_loop()
            for sock in self._server.sockets:
                loop.remove_reader(sock.fileno())
            for _ in range(3):
                await asyncio.sleep(0)
            self._server.close()
        for _ in range(5):  # connections whose handler has yet to start
            await asyncio.sleep(0.005)
            if not self._clients:
                break
            for task in list(self._clients):
                task.cancel()
            await asyncio.gather(*self._clients, return_exceptions=True)
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None

    # --- one connection ---------------------------------------------------------------------
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        replies: asyncio.Queue[tuple[float, str] | None] = asyncio.Queue()
        sender = asyncio.create_task(self._send(writer, replies))
        try:
            while True:
                try:
                    line = await reader.readline()
                except (ConnectionError, ValueError):  # reset, or a line over 64 KiB
                    break
                if not line:
                    break
                arrived = time.monotonic()
                try:
                    reply = self.controller.handle(line.decode("latin-1").rstrip("\r\n"))
                except Exception:  # a bug must not take the controller down
                    _log.exception("ACL message %r failed", line)
                    reply = None
                if reply is not None:
                    replies.put_nowait((arrived + self.reply_delay_s, reply))
                if not line.endswith(TERMINATOR.encode()):
                    break  # end of stream after an unterminated last message
            replies.put_nowait(None)
            await sender
        except asyncio.CancelledError:
            pass
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender  # no task left pending when the loop closes
            with contextlib.suppress(asyncio.CancelledError, Exception):
                writer.transport.abort() if self._stopping else writer.close()
                await asyncio.wait_for(writer.wait_closed(), 1.0)  # closed before the loop
            self._clients.discard(task)

    async def _send(self, writer: asyncio.StreamWriter,
                    replies: asyncio.Queue[tuple[float, str] | None]) -> None:
        while (item := await replies.get()) is not None:
            due, reply = item
            while (wait := max(due, self._frozen_until) - time.monotonic()) > 0.0:
                await asyncio.sleep(wait)
            try:
                writer.write((reply + TERMINATOR).encode("ascii", "replace"))
                await writer.drain()
            except ConnectionError:
                return
