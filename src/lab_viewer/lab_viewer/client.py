"""A minimal client of the live view (Foxglove's WebSocket protocol, subprotocol
foxglove.sdk.v1, over `websockets`): what the Foxglove app does on connecting, for the tests,
bench/viewer_rtf.py and a script that checks a view without the app. It subscribes to every
channel advertised (or to `topics`) and keeps each message as (receive time s, log time ns,
payload: the serialized CDR) per topic, and the server's time messages."""

from __future__ import annotations

import json
import struct
import threading
import time
from collections.abc import Callable, Collection

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME = 0x01, 0x02  # binary opcodes, server to client
MESSAGE_HEADER = struct.Struct("<BIQ")  # opcode, subscription id, log time (ns)
TIME_MESSAGE = struct.Struct("<BQ")


class ViewClient:
    """Connected and reading (a thread of its own) from construction until `close()`."""

    def __init__(self, url: str, topics: Collection[str] | None = None,
                 open_timeout_s: float = 10.0) -> None:
        self.topics = topics
        self.channels: dict[int, dict] = {}  # channel id -> its advertisement
        self.messages: dict[str, list[tuple[float, int, bytes]]] = {}
        self.times: list[int] = []
        self.server_info: dict = {}
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=open_timeout_s,
                          max_size=None, legacy=True)  # closed by close(), not a with
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                elif frame[0] == MESSAGE_DATA:
                    _, sub, log_ns = MESSAGE_HEADER.unpack_from(frame)
                    topic = self.channels[sub]["topic"]  # subscription id = channel id
                    self.messages.setdefault(topic, []).append(
                        (time.monotonic(), log_ns, bytes(frame[MESSAGE_HEADER.size:])))
                elif frame[0] == TIME:
                    self.times.append(TIME_MESSAGE.unpack_from(frame)[1])
        except ConnectionClosed:
            pass

    def _control(self, message: dict) -> None:
        if message["op"] == "serverInfo":
            self.server_info = message
        elif message["op"] == "advertise":
            wanted = [c for c in message["channels"]
                      if self.topics is None or c["topic"] in self.topics]
            self.channels.update({c["id"]: c for c in wanted})
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": c["id"], "channelId": c["id"]} for c in wanted]}))

    def schema_name(self, topic: str) -> str:
        return next(c["schemaName"] for c in self.channels.values() if c["topic"] == topic)

    def wait_for(self, predicate: Callable[[ViewClient], bool], timeout_s: float) -> bool:
        """Until predicate(self) holds (True) or `timeout_s` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self):
            if time.monotonic() > deadline or not self.reader.is_alive():
                return predicate(self)
            time.sleep(0.01)
        return True

    def close(self) -> None:
        self.ws.close()
        self.reader.join(timeout=5.0)
