"""The depth sensor: Telemetry.pressure_pa on the wire, the virtual LAUV's pressure sensor and
the station's depth from it (docs/protocol.md, "Depth from pressure")."""

import numpy as np
import pytest

from geoauv.sensing.estimator import Estimator, depth_from_pressure
from geoauv.station import protocol as p
from geoauv.station.maneuvers import load_map
from geoauv.station.virtual import SensorModel, VirtualVehicle
from geoauv.vehicle import Vehicle


def test_depth_from_pressure_by_hand() -> None:
    # 1 m of fresh water: 1000 kg/m^3 x 9.80665 m/s^2 x 1 m = 9806.65 Pa
    assert depth_from_pressure(101325 + 9806.65, 101325) == pytest.approx(1.0, abs=1e-12)
    # 10 m of sea water (1025 kg/m^3): 100518.1625 Pa, about one atmosphere
    assert depth_from_pressure(201843.1625, 101325, 1025.0) == pytest.approx(10.0, abs=1e-9)
    assert depth_from_pressure(101325, 101325) == 0.0


def test_pressure_travels_in_the_telemetry_frame() -> None:
    t = p.Telemetry(1.5, (1, -2, -200), 12000, 7, 9, (10, -10, 0, 0, 0, 0), 255, False, 250_000)
    frame = p.encode(t, 3)
    assert frame[4] == 30  # payload: 26 bytes before (2+6+2+4+4+6+1+1), u32 pressure added
    assert int.from_bytes(frame[5 + 26:5 + 30], "little") == 250_000
    [(seq, back)] = p.FrameDecoder().feed(frame)
    assert back == t
    with pytest.raises(ValueError):  # uint32: no negative pressure on the wire
        p.encode(p.Telemetry(0.0, (0, 0, 0), 0, 0, 0, (0,) * 6, 255, False, -1), 0)


def _sim(depth: float, **sensor) -> VirtualVehicle:
    vehicle = Vehicle.load("lauv")
    return VirtualVehicle(vehicle, load_map(vehicle=vehicle), (0, 0, depth, 0, 0, 0),
                          SensorModel(**sensor))


def test_virtual_pressure_sensor_reads_the_water_column() -> None:
    sim = _sim(2.0)  # held still at 2 m until the first command
    readings = np.array([sim.telemetry().pressure_pa for _ in range(400)])
    exact = 101325 + 1000 * 9.80665 * 2.0  # 120938.3 Pa
    assert np.all(readings % 20 == 0)  # the 20 Pa resolution
    assert abs(readings.mean() - exact) < 5.0  # 10 Pa noise over 400 samples: 0.5 Pa sd
    assert readings.std() == pytest.approx(np.sqrt(10.0**2 + 20.0**2 / 12), rel=0.2)
    est = Estimator(calibration_samples=1)
    for k in range(50):
        tele = sim.telemetry()
        est.update(p.Telemetry(**{**tele.__dict__, "vehicle_ms": 10 * k}))
    assert est.orientation.depth == pytest.approx(2.0, abs=0.01)


def test_pressure_sensor_range_and_no_sensor() -> None:
    deep = _sim(400.0, pressure_noise_pa=0.0)  # 4.02 MPa beyond the 3 MPa range: clipped
    assert deep.telemetry().pressure_pa == 3_000_000
    est = Estimator(calibration_samples=1)
    est.update(p.Telemetry(0.0, (0, 0, -200), 0, 0, 0, (0,) * 6, 255, False))
    assert est.orientation.depth is None  # pressure 0: the vehicle has no depth sensor

