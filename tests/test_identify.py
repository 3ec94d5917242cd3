"""Identification (thesis Appendix B, section 4.2): sections, components, tow, decay, project.

Reference numbers come from closed forms (circle, ellipse, ln cosh fall, 1/(1 + c t) spin-down,
box inertias), published tables (DNV-RP-H103 Table A-1; Newman, Marine Hydrodynamics, Table
4.2) and synthetic data from a known vehicle.
"""

import filecmp
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from geoauv.cli import main
from geoauv.identify import section, synthetic
from geoauv.identify.components import (
    Component,
    added_mass,
    load_components,
    mass_properties,
    own_inertia,
)
from geoauv.identify.decay import Record, ballasted, fit_decay, load_decay, simulate_record
from geoauv.identify.project import identify_project, vehicle_toml
from geoauv.identify.tow import AxisData, TowExperiment, analyse, fall_distance, load_tow
from geoauv.mission import load_mission
from geoauv.runner import fly, plan_mission
from geoauv.vehicle import Vehicle

EXAMPLES = "examples/identify"
RHO = 1000.0


# --- two-dimensional sections -------------------------------------------------------------

def _ellipse(a: float, b: float, n: int = 600) -> np.ndarray:
    theta = np.linspace(0.0, 2 * np.pi, n + 1)[:-1]
    return np.column_stack((a * np.cos(theta), b * np.sin(theta)))


def test_ellipse_added_mass_matches_closed_form() -> None:
    # Semi-axes a (x), b (y): m_xx = rho pi b^2, m_yy = rho pi a^2, j = rho pi (a^2-b^2)^2 / 8.
    m = section.polygon_added_mass(_ellipse(2.0, 0.5), RHO)
    assert m[0, 0] == pytest.approx(RHO * np.pi * 0.25, rel=5e-3)
    assert m[1, 1] == pytest.approx(RHO * np.pi * 4.0, rel=5e-3)
    assert m[2, 2] == pytest.approx(RHO * np.pi * (4.0 - 0.25) ** 2 / 8, rel=5e-3)
    assert abs(m[0, 1]) < 1e-6 * m[1, 1]


def test_square_matches_newman() -> None:
    # Newman Table 4.2: square of side 2a, m = 4.754 rho a^2, rotation 0.725 rho a^4.
    m = section.polygon_added_mass(section.rectangle_contour(2.0, 2.0, 80), RHO)
    assert m[0, 0] == pytest.approx(4.754 * RHO, rel=2e-3)
    assert m[2, 2] == pytest.approx(0.725 * RHO, rel=2e-3)


@pytest.mark.parametrize(("ratio", "ca"), [(10, 1.14), (5, 1.21), (2, 1.36), (1, 1.51),
                                           (0.5, 1.70), (0.2, 1.98), (0.1, 2.23)])
def test_rectangles_match_dnv_table(ratio: float, ca: float) -> None:
    # DNV-RP-H103 Table A-1: side 2a across the motion, 2b along it, m = C_A rho pi a^2.
    across, along = ratio, 1.0
    assert section.rectangle_added_mass(across, along, RHO) == pytest.approx(
        ca * RHO * np.pi * (across / 2) ** 2, rel=6e-3)


def test_spline_table_agrees_with_direct_solution() -> None:
    for ratio in (0.013, 0.37, 1.7, 23.0):
        direct = section.polygon_added_mass(section.rectangle_contour(1.0, ratio, 80), 1.0)
        assert section.rectangle_added_mass(1.0, ratio, 1.0) == pytest.approx(direct[1, 1],
                                                                               rel=2e-3)
        longer = max(1.0, ratio)
        assert section.rectangle_rotational_added_mass(1.0, ratio, 1.0) == pytest.approx(
            direct[2, 2], rel=3e-3)
        assert longer > 0


# --- components ------------------------------------------------------------------------------

def _box(name, size, position, mass, **kw) -> Component:
    return Component(name=name, shape="box", size=size, axis=-1, position=position, mass=mass,
                     volume=kw.pop("volume", None), inertia=kw.pop("inertia", "solid"),
                     wetted=kw.pop("wetted", True), **kw)


def test_box_inertias_by_hand() -> None:
    solid = _box("b", (0.3, 0.2, 0.1), (0, 0, 0), 1.2)
    assert own_inertia(solid) == pytest.approx(1.2 / 12 * np.array([0.05, 0.10, 0.13]))
    # Thin-walled cube: I = 5/18 m a^2 (six plates: 2 faces m/6 (a^2/6) + 4 faces m/6
    # (a^2/12 + a^2/4)).
    cube = _box("c", (0.2, 0.2, 0.2), (0, 0, 0), 0.6, inertia="shell")
    assert own_inertia(cube) == pytest.approx(np.full(3, 5 / 18 * 0.6 * 0.04))


def test_mass_properties_of_two_parts_by_hand() -> None:
    a = _box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0), 1.0)  # 1 L
    b = _box("b", (0.1, 0.1, 0.1), (0.2, 0.0, 0.1), 3.0, volume=0.0005)
    props = mass_properties((a, b))
    assert props.center_of_gravity == pytest.approx([0.15, 0.0, 0.075])
    assert props.center_of_buoyancy == pytest.approx([0.2 / 3, 0.0, 0.1 / 3])
    assert props.buoyancy - props.weight == pytest.approx(9.80665 * (1.5 - 4.0))
    # Iyy about the CG: own (m/12)(0.01 + 0.01) each + m d^2 with d = (dx, dz).
    own = (1.0 + 3.0) * 0.02 / 12
    parallel = 1.0 * (0.15**2 + 0.075**2) + 3.0 * (0.05**2 + 0.025**2)
    assert props.inertia[1] == pytest.approx(own + parallel)


def test_slender_prism_and_cylinder_by_strip_theory() -> None:
    prism = _box("p", (1.0, 0.2, 0.2), (0, 0, 0), 1.0)
    values = added_mass((prism,)).values
    sway = 1.51 * RHO * np.pi * 0.1**2  # DNV square section, per metre
    assert values[1] == pytest.approx(sway, rel=5e-3)
    assert values[5] == pytest.approx(sway / 12, rel=5e-3)  # yaw: integral of x^2 a dx
    cyl = Component(name="c", shape="cylinder", size=(0.04, 0.04, 0.5), axis=2,
                    position=(0.3, 0.0, 0.0), mass=0.5, volume=None, inertia="solid",
                    wetted=True)
    out = added_mass((cyl,), about=np.zeros(3)).values
    a = RHO * np.pi * 0.02**2 * 0.5
    assert out[0] == pytest.approx(a) and out[1] == pytest.approx(a)
    # Yaw about the origin: the cylinder's centre moves sideways at 0.3 Omega.
    assert out[5] == pytest.approx(0.3**2 * a, rel=2e-2)
    assert out[3] == pytest.approx(a * 0.5**2 / 12)  # roll: sections moving in y at Omega z


def test_lauv_reconstruction_and_table4() -> None:
    parts, fluid = load_components(f"{EXAMPLES}/lauv-components.toml")
    props = mass_properties(parts, fluid)
    assert props.mass == pytest.approx(2.268)
    lauv = np.diag(Vehicle.load("lauv").metric)
    ours = np.concatenate((np.full(3, props.mass), props.inertia)) + added_mass(
        parts, fluid).values
    ratio = ours / lauv
    # m1..m3, j1, j3 within 25 % of Table 4; j2 ten times smaller (docs/identification.md).
    assert np.all(np.abs(ratio[[0, 1, 2, 3, 5]] - 1) < 0.25)
    assert 0.07 < ratio[4] < 0.14


# --- tow ---------------------------------------------------------------------------------------

def test_fall_distance_matches_numerical_integration() -> None:
    drag, force, inertia = 7.5, 13.3, 5.0
    sol = solve_ivp(lambda t, y: [y[1], (force - drag * y[1] ** 2) / inertia], (0, 1.3),
                    [0, 0], rtol=1e-11, atol=1e-13)
    assert fall_distance(1.3, drag, force, inertia) == pytest.approx(sol.y[0, -1], rel=1e-8)


@pytest.fixture(scope="module")
def truth() -> Vehicle:
    return synthetic.truth_vehicle(f"{EXAMPLES}/lauv-components.toml")[0]


def _tow_dataset(truth: Vehicle, seed: int) -> TowExperiment:
    text = synthetic.tow_file(truth, np.random.default_rng(seed))
    import tomllib

    from geoauv.identify import tow as tow_module
    data = tomllib.loads(text)
    trimmed = ballasted(truth)
    axes = []
    for k, name in enumerate(("surge", "sway", "heave")):
        entry = data["axis"][name]
        trials = tuple(tow_module.Trial(weight=t["weight"] * 0.45359237,
                                        fall_time=t["fall_time_s"],
                                        tension=np.array(t["tension"]) * 9.80665)
                       for t in entry["trial"])
        axes.append(AxisData(axis=name, area=entry["reference_area_m2"],
                             inertia=float(trimmed.metric[k, k]), trials=trials))
    return TowExperiment(file="synthetic", height=0.94, density=1000.0, gravity=9.80665,
                         friction=0.0, model="accelerating", synthetic=True, description="",
                         axes=tuple(axes))


def test_tow_confidence_intervals_cover_the_truth(truth) -> None:
    hits, total = 0, 0
    for seed in range(40):
        for k, result in enumerate(analyse(_tow_dataset(truth, seed))):
            hits += result.interval[0] <= synthetic.TRUE_DRAG[k] <= result.interval[1]
            total += 1
    assert 0.88 <= hits / total <= 1.0  # nominal 95 %, 120 intervals


def test_steady_model_overestimates_an_accelerating_fall(truth) -> None:
    exp = _tow_dataset(truth, 7)
    steady = analyse(replace(exp, model="steady"))
    for k, result in enumerate(steady):
        assert result.drag > 1.5 * synthetic.TRUE_DRAG[k]


def test_tow_file_reads_units() -> None:
    exp = load_tow(f"{EXAMPLES}/lauv-drag-tow.toml")
    first = exp.axes[0].trials[0]
    assert first.weight == pytest.approx(0.45359237)
    assert exp.model == "accelerating" and exp.synthetic


# --- decay -------------------------------------------------------------------------------------

def test_yaw_spin_down_matches_closed_form() -> None:
    # Pure yaw is decoupled: j3 r' = -D6 r|r|, r = r0 / (1 + D6 r0 t / j3).
    v = Vehicle.load("lauv")
    v = replace(v, drag=np.array([7.5, 7.7, 11.8, 0.001, 0.003, 0.002]))
    t = np.linspace(0, 10, 50)
    rec = Record(name="yaw", axis=2, release_angle=0.0, time=t, rate=t * 0, bias=0.0)
    rate = simulate_record(v, rec, 0.8)
    j3 = v.metric[5, 5]
    assert rate == pytest.approx(0.8 / (1 + 0.002 * 0.8 * t / j3), rel=1e-6)


def test_decay_fit_recovers_known_drag_within_intervals() -> None:
    fit = fit_decay(load_decay(f"{EXAMPLES}/lauv-decay.toml"))
    for k in range(3):
        low, high = fit.interval[fit.names.index(f"D{4 + k}")]
        assert low <= synthetic.TRUE_DRAG[3 + k] <= high
    assert math.degrees(fit.residual_rms) == pytest.approx(
        math.hypot(synthetic.GYRO_SIGMA, 1 / math.sqrt(12)), rel=0.1)


def test_decay_fit_of_buoyancy_offset(tmp_path) -> None:
    synthetic.write_examples(tmp_path, f"{EXAMPLES}/lauv-components.toml", seed=5)
    text = (tmp_path / "lauv-decay.toml").read_text().replace("fit_buoyancy_offset = false",
                                                              "fit_buoyancy_offset = true")
    (tmp_path / "lauv-decay.toml").write_text(text)
    fit = fit_decay(load_decay(tmp_path / "lauv-decay.toml"))
    truth = Vehicle.load(tmp_path / "lauv-truth.toml")
    low, high = fit.interval[fit.names.index("z_B")]
    assert low <= truth.center_of_buoyancy[2] <= high
    for k in range(3):
        low, high = fit.interval[fit.names.index(f"D{4 + k}")]
        assert low <= synthetic.TRUE_DRAG[3 + k] <= high


# --- project and CLI ---------------------------------------------------------------------------

def _same_up_to_round_off(made, shipped) -> bool:
    """Equal files, or TOML files whose values agree to 1e-12 (a standard deviation's last
    digit differs between numpy releases: 0.0899741401513082 and 0.08997414015130832), a
    vector's entries to 1e-12 of its largest (a component zero by symmetry comes out as
    round-off of the others: the centre of buoyancy's y 1.9e-19 m beside its 0.014 m with
    numpy 2.4.6 and scipy-openblas 0.3.31, 0.0 in the shipped file)."""
    if filecmp.cmp(made, shipped, shallow=False):
        return True
    if not str(made).endswith(".toml"):
        return False
    import tomllib

    def same(a, b, scale: float = 0.0) -> bool:
        if isinstance(a, dict):
            return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k])
                                                                        for k in a)
        if isinstance(a, list):
            size = max((abs(v) for v in a if isinstance(v, float)), default=0.0)
            return (isinstance(b, list) and len(a) == len(b)
                    and all(same(x, y, size) for x, y in zip(a, b, strict=True)))
        if isinstance(a, float) and isinstance(b, float):
            return a == pytest.approx(b, rel=1e-12, abs=max(1e-12 * scale, 1e-300))
        return a == b

    with open(made, "rb") as f, open(shipped, "rb") as g:
        return same(tomllib.load(f), tomllib.load(g))


def test_examples_are_the_seed_1_synthesis(tmp_path) -> None:
    synthetic.write_examples(tmp_path, f"{EXAMPLES}/lauv-components.toml", seed=1)
    for name in ("lauv-truth.toml", "lauv-drag-tow.toml", "lauv-decay.toml", "decay-roll.csv",
                 "decay-pitch.csv", "decay-yaw.csv"):
        assert _same_up_to_round_off(tmp_path / name, f"{EXAMPLES}/{name}"), name


def test_identified_vehicle_loads_and_flies(tmp_path) -> None:
    told: list[str] = []
    result = identify_project(f"{EXAMPLES}/lauv-project.toml", stage=told.append)
    # the project has components, a tow and a decay file: every stage, in order (progress)
    assert told == ["reading", "added mass", "drag tow", "decay fit"]
    out = tmp_path / "v.toml"
    out.write_text(vehicle_toml(result))
    vehicle = Vehicle.load(out)
    sigma = result.drag_sigma
    for k in range(6):  # within 2.6 sigma (t, 7 dof) of the truth
        assert abs(vehicle.drag[k] - synthetic.TRUE_DRAG[k]) < 2.6 * sigma[k] * 1.0001 + 1e-6
    assert vehicle.metric == pytest.approx(result.estimate.metric * np.eye(6), rel=1e-5)
    flight = fly(plan_mission(load_mission("mission1"), vehicle))
    assert flight.position_error.max() < 1e-6


def test_cli_writes_vehicle_with_uncertainties(tmp_path, capsys) -> None:
    for name in ("lauv-components.toml", "lauv-drag-tow.toml"):
        (tmp_path / name).write_text(open(f"{EXAMPLES}/{name}").read())
    (tmp_path / "p.toml").write_text('[vehicle]\nname = "x"\n[sources]\ncomponents = '
                                     '"lauv-components.toml"\ndrag_tow = "lauv-drag-tow.toml"\n')
    out = tmp_path / "out" / "x.toml"
    assert main(["identify", "vehicle", str(tmp_path / "p.toml"), "--out", str(out),
                 "--figures", str(tmp_path / "fig")]) == 0
    text = out.read_text()
    assert "# D1 = " in text and "falling-weight tow" in text and "+- " in text
    assert "not identified" in text  # D4..D6 without a decay file
    assert (tmp_path / "fig" / "tow.png").stat().st_size > 10000
    assert Vehicle.load(out).name == "x"
    assert main(["identify", "vehicle", str(tmp_path / "p.toml"), "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize(("file", "text", "message"), [
    ("c.toml", '[[component]]\nname = "a"\nshape = "sphere"\n', "field 'component[0].shape'"),
    ("c.toml", '[[component]]\nname = "a"\nshape = "box"\nsize_m = [1, 2]\n',
     "component[0].size_m"),
    ("t.toml", '[experiment]\ndrop_height_m = 0.94\n[axis.surge]\nreference_area_m2 = 0.01\n'
     '[[axis.surge.trial]]\nweight = 1\nfall_time_s = 1\ntension = [1]\n', "inertia_kg"),
])
def test_malformed_files_give_one_line(tmp_path, capsys, file, text, message) -> None:
    path = tmp_path / file
    path.write_text(text)
    command = "added-mass" if file == "c.toml" else "drag-tow"
    assert main(["identify", command, str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_bad_gyro_csv_names_the_row(tmp_path, capsys) -> None:
    (tmp_path / "r.csv").write_text("time_s,rate_deg_s\n0,1\n0.01,x\n")
    (tmp_path / "d.toml").write_text('[experiment]\nvehicle = "lauv"\n[[record]]\n'
                                     'axis = "roll"\nrelease_angle_deg = 20\ndata = "r.csv"\n')
    assert main(["identify", "decay", str(tmp_path / "d.toml")]) == 2
    err = capsys.readouterr().err
    assert "line 3" in err and err.count("\n") == 1
    (tmp_path / "r.csv").write_text("time_s,rate_deg_s\n0,1\n0,2\n")
    assert main(["identify", "decay", str(tmp_path / "d.toml")]) == 2
    assert "line 3: time_s = 0: expected a time after" in capsys.readouterr().err


def test_cli_reports(capsys) -> None:
    assert main(["identify", "added-mass", f"{EXAMPLES}/lauv-components.toml", "--compare",
                 "lauv"]) == 0
    out = capsys.readouterr().out
    assert "B - W" in out and "ratio" in out
    assert main(["identify", "drag-tow", f"{EXAMPLES}/lauv-drag-tow.toml", "--vehicle",
                 f"{EXAMPLES}/lauv-truth.toml", "--json"]) == 0
    assert '"D_kg_per_m"' in capsys.readouterr().out
