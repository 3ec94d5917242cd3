"""The whitelist formula parser: no code runs, no formula hangs, valid profiles are unchanged."""

import json
import math
import time

import pytest
import sympy as sp

from geoauv.cli import main
from geoauv.errors import InputError
from geoauv.formula import parse_formula
from geoauv.motion import profile

U = sp.Symbol("u")
PAYLOAD = "__import__('os').system('touch PWNED') * 0 + 3*u**2 - 2*u**3"


def mission_file(path, reparameterization):
    path.write_text(f"""[mission]
name = "evil"
[start]
position_m = [0.0, 0.0, 1.0]
euler_deg = [0.0, 0.0, 0.0]
[[segment]]
motion = "surge"
amount = 1.0
duration_s = 60.0
reparameterization = {json.dumps(reparameterization)}
""")
    return path


def test_the_pwned_payload_runs_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    mission = mission_file(tmp_path / "evil.toml", PAYLOAD)
    assert main(["mission", "check", str(mission)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "segment[1].reparameterization" in err
    assert not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("text", [
    "__import__('os')", "u.__class__", "[u][0]", "'u'", "lambda: u", "eval('u')",
    "(u for u in [1])", "u if u else 1", "u < 1", "1j*u", "x*u", "True*u", "u @ u",
    "sin(u, 2)", "sin(x=u)", "u // 2", "u % 2",
])
def test_anything_outside_the_whitelist_is_refused(text):
    with pytest.raises(InputError, match="formula"):
        parse_formula(text, {"u": U})


@pytest.mark.parametrize("text", ["0*9**9**9", "9**9**9", "(2**64)**64", "10**99*u",
                                  "u**(10**6)", "exp(10**9)", "1/0", "sqrt(-1)*u",
                                  "log(0)*u", "u**u", "(" * 240 + "u" + ")" * 240,
                                  "u+" * 300 + "u"])
def test_huge_unbounded_or_non_real_formulas_are_refused_at_once(text):
    clock = time.perf_counter()
    with pytest.raises(InputError):
        parse_formula(text, {"u": U})
    assert time.perf_counter() - clock < 5  # a guard against a hang, not a speed claim


@pytest.mark.parametrize("text", ["sqrt(u - 2)", "log(u - 1)", "1/(u - 0.5)",
                                  "asin(2*u) + 3*u**2 - 2*u**3"])
def test_a_profile_that_is_complex_or_infinite_on_the_interval_is_refused(text):
    with pytest.raises(InputError, match="real and finite"):
        profile(text)


# Poles and bad places between the 101 check points (0.01 apart), each at a place found by
# hand: 1/(u - 0.5037) at u = 0.5037; tan(5u) at 5u = pi/2, u = pi/10; 1/sin(10u - 3.3) at
# 10u - 3.3 = k pi, first at k = -1, u = (3.3 - pi)/10 = 0.01584 (the search reports the
# first in [0, 1]); a tiny pole added to the cubic at 0.50371.
@pytest.mark.parametrize("text,where", [
    ("3*u**2 - 2*u**3 + 1e-6/(u - 0.5037)", 0.5037),
    ("3*u**2 - 2*u**3 + 1e-9*tan(5*u)", math.pi / 10),
    ("3*u**2 - 2*u**3 + 1e-9/sin(10*u - 3.3)", (3.3 - math.pi) / 10),
    ("3*u**2 - 2*u**3 + 0.001/(u - 0.50371)", 0.50371),
])
def test_a_pole_between_the_check_points_is_found(text, where):
    assert profile_pole_free_on_grid(text)  # the 101 points alone would let it through
    with pytest.raises(InputError, match="real and finite") as caught:
        profile(text)
    at = float(str(caught.value).split("near u = ")[1].split(":")[0])
    assert at == pytest.approx(where, abs=1e-6)


def profile_pole_free_on_grid(text: str) -> bool:
    import numpy as np

    f = sp.lambdify(U, parse_formula(text, {"u": U}), "numpy")
    return bool(np.all(np.isfinite(f(np.linspace(0.0, 1.0, 101)))))


def test_a_mission_with_a_pole_between_check_points_is_refused_at_check(tmp_path, capsys):
    mission = mission_file(tmp_path / "pole.toml", "3*u**2 - 2*u**3 + 1e-6/(u - 0.5037)")
    clock = time.perf_counter()
    assert main(["mission", "check", str(mission)]) == 2  # used to be "feasible", then a hang
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "near u = 0.5037" in err
    assert time.perf_counter() - clock < 30  # a guard against a hang, not a speed claim


@pytest.mark.parametrize("text", ["3*u**2 - 2*u**3", "(1 - cos(pi*u))/2",
                                  "10*u**3 - 15*u**4 + 6*u**5",
                                  "3*u**2 - 2*u**3 + 1e-3*u**2*(1 - u)**2/(u**2 - 2*u + 2)"])
def test_smooth_profiles_are_proved_finite(text):
    from geoauv.intervals import finite_on

    expr = parse_formula(text, {"u": U})
    assert all(finite_on(sp.diff(expr, U, k), U, 0.0, 1.0) is None for k in range(3))


def test_valid_profiles_give_the_hand_derived_numbers():
    # cubic p = 3u^2 - 2u^3: p(1/4) = 3/16 - 2/64, p' = 6u - 6u^2, p'' = 6 - 12u.
    p, dp, ddp = profile("3*u**2 - 2*u**3")(0.25)
    assert (p, dp, ddp) == pytest.approx((0.15625, 1.125, 3.0), abs=1e-15)
    # (1 - cos(pi u))/2 at u = 1/3: 1/4, pi sin(pi/3)/2 = pi sqrt(3)/4, pi^2 cos(pi/3)/2.
    p, dp, ddp = profile("(1 - cos(pi*u))/2")(1 / 3)
    assert (p, dp, ddp) == pytest.approx((0.25, math.pi * math.sqrt(3) / 4, math.pi**2 / 4),
                                         abs=1e-14)
    # quintic 10u^3 - 15u^4 + 6u^5 at 1/2: 1/2, 30u^2 - 60u^3 + 30u^4 = 15/8, 60u - 180u^2
    # + 120u^3 = 0.
    p, dp, ddp = profile("10*u**3 - 15*u**4 + 6*u**5")(0.5)
    assert (p, dp, ddp) == pytest.approx((0.5, 1.875, 0.0), abs=1e-14)


def test_the_parser_rebuilds_the_same_expression_sympy_would():
    text = "-(1 - cos(pi*u))/2 + E**2 * u**3 / 4 - sqrt(2)*tanh(u)"
    expected = (-(1 - sp.cos(sp.pi * U)) / 2 + sp.E**2 * U**3 / 4
                - sp.sqrt(2) * sp.tanh(U))
    assert sp.simplify(parse_formula(text, {"u": U}) - expected) == 0
