"""A fake NXT brick that answers nxt-python's direct commands, backed by the virtual LAUV.

It is the ``sock`` nxt-python's ``Brick`` talks to: ``send(telegram)`` / ``recv()``. Output
ports B, C drive the XL motors; I2C writes to the Mindsensors multiplexer (address 0xB4,
registers 0x42.. direction/speed) drive the RCX motors; GET_IN_VALS on the gyro port returns
600 + rate; I2C reads of the HiTechnic accelerometer (0x02, register 0x42) return its counts.
``unplugged = True`` makes every telegram fail as a USB transfer to a vanished device does
(pyusb's USBError is an OSError).
"""

import struct

import numpy as np

from geoauv.station.nxt_hardware import GYRO_ZERO, MUX_I2C, MUX_REGISTERS


class FakeBrick:
    type = "usb"  # what nxt-python's backends report
    def __init__(self, sim, gyro_port=1, accel_port=2, mux_port=3):
        self.sim = sim
        self.ports = {"gyro": gyro_port - 1, "accel": accel_port - 1, "mux": mux_port - 1}
        self.outputs = {}
        self.mux = {k: (0, 0) for k in MUX_REGISTERS}
        self.tones = []
        self.pending = {}
        self.replies = []
        self.telegrams = 0
        self.unplugged = False

    # the nxt-python socket interface
    def send(self, data: bytes) -> None:
        if self.unplugged:
            raise OSError(19, "No such device (it may have been disconnected)")
        self.telegrams += 1
        kind, opcode, args = data[0], data[1], data[2:]
        reply = getattr(self, f"_op_{opcode:02x}")(args)
        if not kind & 0x80:
            self.replies.append(bytes((0x02, opcode, 0)) + (reply or b""))

    def recv(self) -> bytes:
        return self.replies.pop(0)

    def close(self) -> None:
        pass

    # direct commands
    def _op_03(self, a):  # PLAY_TONE
        self.tones.append(struct.unpack("<HH", a[:4]))

    def _op_04(self, a):  # SET_OUTPUT_STATE: port, power, mode, regulation, turn, state, limit
        port, power = a[0], struct.unpack("b", a[1:2])[0]
        self.outputs[port] = power
        self._apply()

    def _op_06(self, a):  # GET_OUTPUT_STATE
        return struct.pack("<BbBBbBIiii", a[0], self.outputs.get(a[0], 0), 0, 0, 0, 0, 0, 0, 0,
                           0)

    def _op_05(self, a):  # SET_INPUT_MODE
        return None

    def _op_07(self, a):  # GET_INPUT_VALUES
        rate = int(round(self.sim.telemetry().gyro_deg_s)) + GYRO_ZERO
        return struct.pack("<BBBBBHHhh", a[0], 1, 0, 0x0B, 0, rate, rate, rate, rate)

    def _op_0b(self, a):  # GET_BATTERY_LEVEL
        return struct.pack("<H", 8123)

    def _op_0e(self, a):  # LS_GET_STATUS
        return bytes((len(self.pending.get(a[0], b"")),))

    def _op_0f(self, a):  # LS_WRITE: port, tx length, rx length, data
        port, tx, rx, data = a[0], a[1], a[2], a[3:]
        device, register, payload = data[0], data[1], data[2:tx]
        if port == self.ports["mux"] and device == MUX_I2C and payload:
            motor = {r: k for k, r in MUX_REGISTERS.items()}[register]
            self.mux[motor] = (payload[0], payload[1])
            self._apply()
        elif port == self.ports["accel"] and rx:
            counts = self.sim.telemetry().accel
            high = [int(np.floor(c / 4)) for c in counts]
            low = [c - 4 * h for c, h in zip(counts, high, strict=True)]
            self.pending[port] = struct.pack("3b3B", *high, *low)[:rx]
        elif rx:
            self.pending[port] = bytes(rx)

    def _op_10(self, a):  # LS_READ
        data = self.pending.pop(a[0], b"")
        return bytes((len(data),)) + data.ljust(16, b"\0")

    def _apply(self):
        """Motor powers in the vehicle's thruster order, from the ports they are wired to."""
        powers = []
        for t in self.sim.vehicle.thrusters:
            if t.port.startswith("mux:"):
                direction, speed = self.mux[int(t.port[4:])]
                sign = {0: 0, 1: 1, 2: -1, 3: 0}[direction]
                powers.append(round(sign * speed * 100 / 255))
            else:
                powers.append(self.outputs.get("ABC".index(t.port), 0))
        self.sim._set(tuple(powers))
        self.sim.held = False
