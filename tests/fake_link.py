"""A link for Station tests without a vehicle: what the station sends is kept in ``sent``
(the frames' messages, in order); nothing comes back (feed the station with
``Station.handle_vehicle``)."""

from geoauv.station import protocol as p


class FakeLink:
    url = "fake://vehicle"

    def __init__(self) -> None:
        self.decoder = p.FrameDecoder()
        self.sent: list[p.Message] = []

    async def send(self, msg: p.Message) -> None:
        self.sent.append(msg)
