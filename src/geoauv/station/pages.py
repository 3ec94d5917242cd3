"""The station's pages: one bounded sender per page, valid JSON only, connection limits.

A page that stops reading must not grow the station: each page has its own sender task and
two bounded queues, the 100 Hz telemetry (``TELEMETRY_BACKLOG`` newest kept: a slow page
loses old telemetry, never the newest) and everything else (status, events, notices;
``OTHER_BACKLOG``). Below the queues aiohttp's writer waits for its 64 KiB buffer to drain,
so a page that never reads holds at most the queues, that buffer and the kernel's; the
WebSocket heartbeat (``HEARTBEAT_S``) closes a page that stops answering pings.

``page_json`` is what goes to the pages and to the recording: standard JSON, never ``NaN``
or ``Infinity`` (a browser's ``JSON.parse`` refuses them; ``geoauv.jsontext``): a non-finite
number becomes null.

``limit_connections`` caps the connections a client (IP address) holds open before it has
shown the token: the oldest is closed when one more arrives, so a flood of unauthenticated
connections cannot lock the token holder out (its own new connection is the newest). (A
limit on the rate of new connections per address would cut what a flood costs the event
loop, but on 127.0.0.1 every client shares one address: it locked the token holder out.)
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque

from aiohttp import web

from geoauv.jsontext import dumps

TELEMETRY_BACKLOG = 4  # telemetry messages queued per page (the newest kept)
OTHER_BACKLOG = 64  # status, event and notice messages queued per page
HEARTBEAT_S = 5.0  # WebSocket ping period; no pong within half of it: the page is closed
MAX_MESSAGE_BYTES = 64 * 1024  # the largest message a page may send (a pad profile is ~1 KB)
KEEPALIVE_S = 10.0  # HTTP: request headers within this of connecting, idle no longer
PENDING_PER_CLIENT = 32  # connections per client address that have not shown the token


def page_json(message: dict) -> str:
    """Standard JSON for a page or the recording: non-finite numbers as null."""
    return dumps(message)


class Page:
    """One open page: its WebSocket, its bounded queues and sender, what it commands."""

    def __init__(self, ws: web.WebSocketResponse | None, number: int) -> None:
        self.ws, self.number = ws, number
        self.telemetry: deque[str] = deque(maxlen=TELEMETRY_BACKLOG)
        self.other: deque[str] = deque(maxlen=OTHER_BACKLOG)
        self.dropped = 0  # messages this page lost to the bounds (it read too slowly)
        self.last_command: float | None = None  # time.monotonic() of its last command
        self.neutral = False  # its last command was neutral (no maneuver, zero wrench)
        self._wake = asyncio.Event()

    def put(self, text: str, telemetry: bool = False) -> None:
        """Queue a message; the oldest of its kind is dropped when the queue is full."""
        queue = self.telemetry if telemetry else self.other
        if len(queue) == queue.maxlen:
            self.dropped += 1
        queue.append(text)
        self._wake.set()

    async def run(self) -> None:
        """Send the queued messages in order (others first) until cancelled or closed."""
        ws = self.ws
        while ws is not None and not ws.closed:
            await self._wake.wait()
            self._wake.clear()
            while self.other or self.telemetry:
                text = self.other.popleft() if self.other else self.telemetry.popleft()
                with contextlib.suppress(ConnectionError, RuntimeError):
                    await ws.send_str(text)
                if ws.closed:
                    return


def limit_connections(server: web.Server, per_client: int = PENDING_PER_CLIENT) -> set:
    """Cap ``server``'s connections per client address that have not shown the token;
    return the set to which the access check adds a connection (its RequestHandler) once
    a request on it has passed (a closed connection leaves it)."""
    trusted: set = set()
    original, lost = server.connection_made, server.connection_lost

    def client(transport) -> object:
        peer = transport.get_extra_info("peername") if transport else None
        return peer[0] if peer else None

    def connection_made(handler, transport) -> None:
        original(handler, transport)
        who = client(transport)
        pending = [h for h in server.connections
                   if h not in trusted and client(h.transport) == who]
        for old in pending[:max(0, len(pending) - per_client)]:  # oldest first
            old.force_close()

    def connection_lost(handler, exc=None) -> None:
        trusted.discard(handler)
        lost(handler, exc)

    server.connection_made, server.connection_lost = connection_made, connection_lost
    return trusted

