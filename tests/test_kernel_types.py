"""The kernels see one type for each input, whatever made the vehicle (issue 25: CI no
slower). numba compiles a kernel once per argument type, and a read-only array is another type
than a writable one: a truth made by ``dataclasses.replace`` (writable drag) beside a shipped
vehicle (frozen arrays) compiled the flight loop and the integrator again, minutes each."""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import typeof

from geoauv import Vehicle
from geoauv.control.flight import FlightSettings, fly
from geoauv.core import loop
from geoauv.core.allocation import allocation
from geoauv.core.forcing import tabled
from geoauv.core.rigid_body import of_vehicle
from geoauv.motion import Plan
from geoauv.runner import Planned, plan_mission_ref


def _variants(lauv: Vehicle) -> list[Vehicle]:
    """Vehicles whose arrays differ in flags only: frozen, writable, Fortran-ordered, int."""
    return [lauv, Vehicle.load("lauv-as-built"), Vehicle.load("bluerov2-heavy"),
            dataclasses.replace(lauv, drag=lauv.drag * 0.7),
            dataclasses.replace(lauv, metric=np.asfortranarray(lauv.metric.copy())),
            dataclasses.replace(lauv, linear_drag=np.zeros(6, dtype=int))]


def test_a_body_has_one_type_whatever_made_its_vehicle(lauv):
    types = {typeof(of_vehicle(v)) for v in _variants(lauv)}
    assert len(types) == 1, types


def test_an_allocation_and_a_table_have_one_type_however_their_arrays_came(lauv):
    pinv = np.linalg.pinv(lauv.thruster_matrix)
    frozen = pinv.copy()
    frozen.flags.writeable = False
    kinds = {typeof(allocation(p, np.zeros((6, 0)), lo, hi))
             for p, lo, hi in [(pinv, *lauv.thrust_limits), (frozen, *lauv.thrust_limits),
                               (np.asfortranarray(pinv), np.array(lauv.thrust_limits[0]),
                                np.array(lauv.thrust_limits[1]))]}
    assert len(kinds) == 1, kinds
    table = np.zeros((3, 7))
    table.flags.writeable = False
    assert typeof(tabled(table)) == typeof(tabled(np.zeros((3, 7)).T.T))


def test_a_replaced_truth_flies_the_compiled_loop_already_loaded(lauv):
    """After a flight on a shipped truth, one on a truth with a writable drag makes numba
    neither compile nor load another flight loop."""
    planned = plan_mission_ref("mission3")
    short = Planned(planned.mission, planned.vehicle, Plan(planned.plan.motions[:1]),
                    planned.reports[:1])
    settings = FlightSettings(control="lqr", rate_hz=20.0)
    fly(short, Vehicle.load("lauv-as-built"), settings)
    loaded = len(loop.fly.signatures)
    fly(short, dataclasses.replace(lauv, drag=lauv.drag * 0.7), settings)
    assert len(loop.fly.signatures) == loaded
