"""Links from the station to a vehicle: TCP (virtual LAUV), serial (XBee), NXT (nxt-python).

Every link offers the same asyncio interface: ``await link.open()``, ``await link.send(msg)``,
``await link.receive()`` (the next message from the vehicle) and ``await link.close()``, plus
``link.decoder`` counters (frames, bad, lost) where bytes are framed.

Every link reports its own loss the same way (``LossReporting``): the first failure after an
open (the vehicle closed the socket, the serial port failed or vanished, the brick stopped
answering) puts one ``Event`` with code 0 on the queue, the reason in ``lost_why``; frames
sent meanwhile are dropped and counted (``dropped``); ``await link.reopen()`` closes it and
opens it again, raising InputError while it cannot. The station reconnects with back-off
(server.py).

URLs: ``tcp://HOST:PORT``; ``serial:///dev/ttyUSB0?baud=57600`` or ``serial://`` followed by
any pyserial URL (``serial://socket://host:port``, ``serial://loop://``); ``nxt://usb``,
``nxt://bluetooth`` or ``nxt://bluetooth/00:16:53:AA:BB:CC`` (needs the optional nxt-python,
``pip install 'geoauv[nxt]'``).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import threading
from urllib.parse import parse_qs, urlsplit

from geoauv.errors import InputError
from geoauv.station import protocol as p
from geoauv.station.loss import LossReporting

DEFAULT_BAUD = 57600  # the XBee Pro 900's default over the NXTBee


class FramedLink(LossReporting):
    """Common part of the byte links: framing, sequence numbers, a queue of messages."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.decoder = p.FrameDecoder()
        self.sequencer = p.Sequencer()
        self.incoming: asyncio.Queue[p.Message] = asyncio.Queue()
        self.take_over = False  # send Claim on connecting (a vehicle with several stations)

    def _feed(self, data: bytes) -> None:
        for _, msg in self.decoder.feed(data):
            self.incoming.put_nowait(msg)

    async def receive(self) -> p.Message:
        return await self.incoming.get()


class TcpLink(FramedLink):
    def __init__(self, url: str, host: str, port: int) -> None:
        super().__init__(url)
        self.host, self.port = host, port
        self._writer: asyncio.StreamWriter | None = None
        self._direct: socket.socket | None = None  # the same connection, for send_now
        self._task: asyncio.Task | None = None

    async def open(self) -> None:
        try:
            reader, self._writer = await asyncio.open_connection(self.host, self.port)
        except OSError as exc:
            raise InputError(f"cannot connect: {exc.strerror or exc}",
                             field="link", value=self.url) from None
        raw = self._writer.get_extra_info("socket")
        self._direct = socket.socket(fileno=os.dup(raw.fileno())) if raw is not None else None
        if self._direct is not None:
            self._direct.settimeout(0.05)
        self._task = asyncio.create_task(self._pump(reader, self._opened()))
        if self.take_over:
            await self.send(p.Claim(0))

    async def _pump(self, reader: asyncio.StreamReader, generation: int) -> None:
        with contextlib.suppress(ConnectionError):
            while data := await reader.read(4096):
                self._feed(data)
        self._mark_lost("the vehicle closed the connection", generation)

    def send_now(self, msg: p.Message) -> bool:
        """Write the frame to the socket directly, from any thread (a duplicate of the
        connection's socket, blocking for at most 50 ms), when nothing is waiting in the
        event loop's buffer (frames stay whole and in order); False otherwise."""
        writer, sock = self._writer, self._direct
        if (not self.up or writer is None or sock is None or writer.is_closing()
                or writer.transport.get_write_buffer_size()):
            return False
        frame = self.sequencer.frame(msg)
        try:
            sock.sendall(frame)
        except OSError:
            return True  # the loop's reader sees the loss and reconnects
        return True

    async def send(self, msg: p.Message) -> None:
        """Send a frame; while the connection is down the frame is dropped (counted in
        ``dropped``), so a lost vehicle costs no error per command."""
        if not self.up or self._writer is None or self._writer.is_closing():
            self.dropped += 1
            return
        self._writer.write(self.sequencer.frame(msg))
        with contextlib.suppress(ConnectionError):
            await self._writer.drain()

    async def close(self) -> None:
        self.up = False
        if self._task:
            self._task.cancel()
            self._task = None
        if self._direct is not None:
            self._direct.close()
            self._direct = None
        if self._writer:
            self._writer.close()


class SerialLink(FramedLink):
    """pyserial port or URL (XBee in transparent mode: the bytes pass through unchanged).

    A thread reads the port; a read or write that fails (the USB adapter unplugged, the
    device gone) is the link's loss, and ``reopen`` opens the same port name again."""

    def __init__(self, url: str, target: str, baud: int) -> None:
        super().__init__(url)
        self.target, self.baud = target, baud
        self._port = None
        self._stop = threading.Event()

    async def open(self) -> None:
        import serial

        try:
            port = serial.serial_for_url(self.target, baudrate=self.baud, timeout=0.05)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise InputError(f"cannot open: {exc}", field="link", value=self.url) from None
        self._port, self._stop = port, threading.Event()
        threading.Thread(target=self._read, args=(port, self._stop, self._opened()),
                         daemon=True).start()

    def _read(self, port, stop: threading.Event, generation: int) -> None:
        while not stop.is_set():
            try:
                data = port.read(256)
            except Exception as exc:  # noqa: BLE001 - pyserial raises several kinds
                if not stop.is_set():
                    self._lost(f"the port failed: {exc}", generation)
                return
            if data:
                self._deliver(data)

    def _deliver(self, data: bytes) -> None:
        with contextlib.suppress(RuntimeError):  # the loop closed: nobody listens
            self._loop.call_soon_threadsafe(self._feed, data)

    def send_now(self, msg: p.Message) -> bool:
        """Write the frame from any thread (pyserial's write blocks until written)."""
        if not self.up or self._port is None:
            return False
        generation = self._generation
        try:
            self._port.write(self.sequencer.frame(msg))
        except Exception as exc:  # noqa: BLE001 - pyserial raises several kinds
            self._lost(f"the port failed: {exc}", generation)
        return True

    async def send(self, msg: p.Message) -> None:
        """Write a frame; dropped (counted) while the port is down."""
        if not self.up:
            self.dropped += 1
            return
        generation = self._generation
        try:
            await asyncio.to_thread(self._port.write, self.sequencer.frame(msg))
        except Exception as exc:  # noqa: BLE001 - pyserial raises several kinds
            self._mark_lost(f"the port failed: {exc}", generation)

    async def close(self) -> None:
        self.up = False
        self._stop.set()
        if self._port:
            with contextlib.suppress(Exception):  # a port already gone
                self._port.close()
            self._port = None


def open_link(url: str, vehicle=None, maneuvers=None):
    """The link for a URL (not yet opened); a malformed URL is one clear error.

    ``vehicle`` and ``maneuvers`` serve the NXT link, which drives the motors itself."""
    parts = urlsplit(url)
    if parts.scheme == "tcp":
        try:
            port = parts.port
        except ValueError:  # not a number or beyond 65535
            port = None
        if not parts.hostname or not port:
            raise InputError("expected tcp://HOST:PORT with a port 1..65535",
                             field="link", value=url)
        return TcpLink(url, parts.hostname, port)
    if parts.scheme == "serial":
        rest = url[len("serial://"):]
        target, _, query = rest.partition("?")
        baud = parse_qs(query).get("baud", [str(DEFAULT_BAUD)])[0]
        if not target or not baud.isdigit():
            raise InputError("expected serial:///dev/ttyUSB0[?baud=N] or "
                             "serial://<pyserial URL>", field="link", value=url)
        return SerialLink(url, target, int(baud))
    if parts.scheme == "nxt":
        from geoauv.station.nxt_link import NxtLink

        return NxtLink(url, vehicle, maneuvers)
    raise InputError("expected tcp://HOST:PORT, serial://PORT or nxt://usb|"
                     "bluetooth", field="link", value=url)
