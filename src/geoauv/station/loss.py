"""How every link to a vehicle (TCP, serial, NXT) reports its loss: one "closed" event on
its queue at the first failure after an open, frames dropped and counted meanwhile,
``reopen`` to open it again (:mod:`geoauv.station.links`, :mod:`geoauv.station.nxt_link`)."""

from __future__ import annotations

import asyncio
import contextlib

from geoauv.station import protocol as p


class LossReporting:
    """Loss and reconnection, shared by every link (TCP, serial, NXT).

    ``_opened()`` after each successful open starts a new connection (its generation);
    ``_lost(why, generation)``, from any thread, reports that connection's failure once (a
    failure of a connection already replaced or closed is ignored); the link is then down
    (``up`` False) until reopened."""

    incoming: asyncio.Queue
    decoder: p.FrameDecoder
    up = False
    dropped = 0
    lost_why = ""
    _generation = 0
    _loop: asyncio.AbstractEventLoop | None = None

    def _opened(self) -> int:
        self._loop = asyncio.get_running_loop()
        self._generation += 1
        self.up = True
        return self._generation

    def _lost(self, why: str, generation: int) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(self._mark_lost, why, generation)

    def _mark_lost(self, why: str, generation: int) -> None:
        if self.up and generation == self._generation:
            self.up, self.lost_why = False, why
            self.incoming.put_nowait(p.Event(0, 0))  # code 0: the link closed

    async def open(self) -> None:
        raise NotImplementedError

    async def close(self) -> None:
        raise NotImplementedError

    def send_now(self, msg: p.Message) -> bool:
        """Send ``msg`` from any thread without the event loop (mission fly's command
        thread); False when this link cannot (then send it through the loop)."""
        return False

    async def reopen(self) -> None:
        """Close the connection (if any) and open it again; InputError when it cannot."""
        await self.close()
        self.decoder.restart()
        await self.open()
