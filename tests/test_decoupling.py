"""Decoupling vector fields: the LAUV's cone, Proposition 2 / Table 3, families for every
scenario (symbolic against numeric), thruster failures, and the CLI."""

import itertools
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geoauv.decoupling import check_field, families, pure_inputs, thruster_inputs
from geoauv.decoupling_symbolic import symbolic_families

M1, M3 = 4.0021, 7.4976  # Table 4
SCENARIOS = [s for r in range(1, 7) for s in itertools.combinations(range(1, 7), r)]
GENERIC = np.diag([2.3, 3.1, 4.7, 0.37, 0.53, 0.71])


@pytest.fixture(scope="module")
def lauv_inputs(lauv):
    return pure_inputs((1, 3, 4, 5, 6), lauv.metric, lauv.drag)


def test_lauv_decoupling_set_is_one_quadric_cone(lauv_inputs):
    # By hand from Table 2: with c2 = 0 the only component of nabla_V V off the span is along
    # X2: ((1,6) + (6,1)) c1 c6 + ((3,4) + (4,3)) c3 c4 = (m1 c1 c6 - m3 c3 c4) / m2.
    (fam,) = families(lauv_inputs)
    assert fam.kind == "quadric cone" and fam.dimension == 4
    form = fam.quadric_in_x()
    form = form / form[0, 5]
    expected = np.zeros((6, 6))
    expected[0, 5] = expected[5, 0] = 1.0
    expected[2, 3] = expected[3, 2] = -M3 / M1
    assert np.allclose(form, expected, atol=1e-9)


@pytest.mark.parametrize("motions", [(1, 4, 5), (3, 5, 6), (1, 3, 5), (4, 5, 6)])
def test_table3_fields_are_decoupling(lauv_inputs, rng, motions):
    (fam,) = families(lauv_inputs)
    for _ in range(20):
        c = np.zeros(6)
        c[[m - 1 for m in motions]] = rng.normal(size=3)
        assert fam.contains(c) and check_field(lauv_inputs, c).decoupling


def test_cone_is_larger_than_table3(lauv_inputs):
    # All five actuated coefficients non-zero, m1 c1 c6 = m3 c3 c4: in no Table 3 subspace.
    c = np.array([1.0, 0.0, 1.0, M1 / M3, 0.3, 1.0])
    assert check_field(lauv_inputs, c).decoupling
    off = c + np.array([0, 0, 0, 0.01, 0, 0])
    assert not check_field(lauv_inputs, off).decoupling
    assert check_field(lauv_inputs, off).in_span


def test_both_rulings_of_the_cone_are_decoupling(lauv_inputs, rng):
    # Non-coordinate 3-planes in the cone: c1 = t c3, c4 = t (m1/m3) c6 for any t.
    for t in rng.normal(size=5):
        c3, c5, c6 = rng.normal(size=3)
        c = np.array([t * c3, 0, c3, t * M1 / M3 * c6, c5, c6])
        assert check_field(lauv_inputs, c).decoupling


def test_sway_is_not_in_the_lauv_span(lauv_inputs):
    result = check_field(lauv_inputs, [0, 1, 0, 0, 0, 0])
    assert not result.in_span and not result.decoupling


@pytest.mark.parametrize("actuated", SCENARIOS)
def test_family_members_decouple_and_perturbations_do_not(lauv, rng, actuated):
    inputs = pure_inputs(actuated, lauv.metric, lauv.drag)
    for fam in families(inputs):
        for _ in range(5):
            c = fam.sample(rng)
            assert check_field(inputs, c, tol=1e-7).decoupling
            assert check_field(inputs, -c, tol=1e-7).decoupling
            if fam.span_dimension < inputs.rank or fam.quadrics:
                off = c + 0.05 * (inputs.basis @ rng.normal(size=inputs.rank))
                assert not check_field(inputs, off, tol=1e-7).decoupling


def test_all_six_inputs_make_every_field_decoupling(lauv, rng):
    inputs = pure_inputs(range(1, 7), lauv.metric, lauv.drag)
    (fam,) = families(inputs)
    assert fam.kind == "linear subspace" and fam.dimension == 6
    assert all(check_field(inputs, rng.normal(size=6)).decoupling for _ in range(20))


@pytest.mark.parametrize("motion", range(1, 7))
def test_single_input_gives_only_its_pure_motion(lauv, motion):
    (fam,) = families(pure_inputs([motion], lauv.metric, lauv.drag))
    assert fam.dimension == 1
    assert np.allclose(np.abs(fam.span[:, 0]), np.eye(6)[motion - 1])


@pytest.mark.parametrize("actuated", SCENARIOS)
def test_symbolic_and_numeric_decompositions_agree(actuated):
    inputs = pure_inputs(actuated, GENERIC, np.ones(6))
    numeric = families(inputs)
    symbolic = [f.numeric(GENERIC) for f in symbolic_families(actuated)]
    from geoauv.decoupling import is_subfamily

    for fam in numeric:  # every numeric family lies in a symbolic one ...
        assert any(is_subfamily(fam, s) for s in symbolic)
    for s in symbolic:  # ... and each symbolic linear subspace or cone is a numeric family
        if s.kind != "intersection of quadrics":
            assert any(is_subfamily(s, f) and is_subfamily(f, s) for f in numeric)


def test_full_thruster_distribution_equals_pure_inputs(lauv):
    (fam,) = families(thruster_inputs(lauv))
    (pure,) = families(pure_inputs((1, 3, 4, 5, 6), lauv.metric, lauv.drag))
    rng = np.random.default_rng(3)
    assert fam.kind == "quadric cone"
    assert all(pure.contains(fam.sample(rng)) for _ in range(10))


def test_lost_xl_motor_leaves_heave_roll_pitch(lauv):
    # With thruster 5 lost, surge comes only with a yaw moment (T column 6): surge and yaw
    # can no longer be flown, alone or combined; heave, roll and pitch remain, each alone.
    inputs = thruster_inputs(lauv, [5])
    found = families(inputs)
    axes = sorted(int(np.argmax(np.abs(f.span[:, 0]))) + 1 for f in found)
    assert axes == [3, 4, 5] and all(f.dimension == 1 for f in found)
    assert not check_field(inputs, [1, 0, 0, 0, 0, 0]).in_span
    surge_yaw = np.linalg.solve(lauv.metric, lauv.thruster_matrix[:, 5])
    assert check_field(inputs, surge_yaw).in_span and not check_field(inputs, surge_yaw).decoupling


@pytest.mark.parametrize("failed", range(1, 7))
def test_every_single_failure_families_decouple(lauv, rng, failed):
    inputs = thruster_inputs(lauv, [failed])
    for fam in families(inputs):
        for _ in range(3):
            c = fam.sample(rng)
            result = check_field(inputs, c, tol=1e-7)
            assert result.decoupling and result.reverse_decoupling


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "geoauv", *args], capture_output=True,
                          text=True)


def test_cli_check_json():
    proc = run_cli("dvf", "check", "--actuated", "1,3,4,5,6", "--xi", "1,0,0,0,0,0.1", "--json")
    out = json.loads(proc.stdout)
    assert out["in_span"] and not out["decoupling"] and out["residual"] > 0
    # Off-span component along X2 of nabla_V V: c1 c6 m1/m2 = 0.1 * 4.0021 / 4.3360
    assert out["outside_component"][1] == pytest.approx(0.1 * M1 / 4.3360)


def test_cli_families_json():
    out = json.loads(run_cli("dvf", "--actuated", "1,3,4,5,6", "--json").stdout)
    assert out["symbolic_families"][0]["equations"] == ["c2 = 0", "c1*c6*m1 - c3*c4*m3 = 0"]
    assert out["families"][0]["kind"] == "quadric cone"


@pytest.mark.parametrize(("args", "message"), [
    (("dvf", "--actuated", "1,7"), "expected 2 whole numbers in [1, 6]"),
    (("dvf", "--failed-thrusters", "9"), "expected a whole number in [1, 6]"),
    (("dvf", "check", "--xi", "1,2"), "--xi = '1,2': expected 6"),
    (("dvf", "--actuated", "1.5"), "expected a whole number"),
])
def test_cli_errors(args, message):
    proc = run_cli(*args)
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1


def _canonical(markdown: str) -> list[tuple]:
    """The catalogue's content without its order: per row the scenario and the set of
    families in each cell, numbers to 4 significant digits (the last digits of an eigen-
    decomposition differ between BLAS builds)."""
    def family(text: str) -> str:
        return re.sub(r"\d+\.\d+(e-?\d+)?", lambda m: f"{float(m.group()):.4g}", text)

    rows = []
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0].isdigit():
            rows.append((cells[1], cells[2], *(tuple(sorted(family(f) for f in c.split("<br>")))
                                               for c in cells[3:])))
    return rows


def test_catalogue_in_docs_is_current():
    doc = Path(__file__).parents[1] / "docs" / "dvf-catalogue.md"
    proc = run_cli("dvf", "--catalogue")
    assert proc.returncode == 0
    made, shipped = _canonical(proc.stdout), _canonical(doc.read_text())
    assert len(made) == 63
    assert made == shipped, "regenerate: geoauv dvf --catalogue > docs/dvf-catalogue.md"


def test_families_are_listed_in_content_order():
    """families() sorts by family_key (kind, dimension, equations), not by solver order."""
    from geoauv.decoupling import family_key

    for actuated in [(2, 3, 5, 6), (1, 2, 3), (3, 4, 5, 6)]:
        found = families(pure_inputs(actuated, GENERIC, np.zeros(6)))
        assert [family_key(f) for f in found] == sorted(family_key(f) for f in found)
        assert len(found) >= 2


def test_cli_all_thrusters_failed_is_one_line():
    proc = run_cli("dvf", "--failed-thrusters", "1,2,3,4,5,6")
    assert proc.returncode == 2
    assert ("--failed-thrusters 1,2,3,4,5,6: failed thrusters = [1, 2, 3, 4, 5, 6]: expected "
            "at most 5") in proc.stderr
