"""Floating foundation (lab_env_node.foundation, its soil lab_env_node.soil) against hand
calculations / closed forms."""

import json
import math

import numpy as np
import pytest

from lab_env_node.foundation import Foundation, FoundationParams
from lab_env_node.foundation_report import foundation_table, plot_sweep
from lab_env_node.soil import (
    equivalent_radii,
    gazetas_embedment_factors,
    gazetas_surface_stiffness,
    lysmer_stiffness,
)

G, NU, RHO_S = 10e6, 0.3, 1900.0
M_TOTAL = 2400 * 4.5 * 3.5 * 2.0 + 1500.0  # 75600 kg block + 1500 kg table = 77100 kg
# Gazetas (1991) Table 1 by hand for 2L x 2B = 4.5 m x 3.5 m, chi = 1.75/2.25 = 0.77778:
#   K_z  = 2*10e6*2.25/0.7 * (0.73 + 1.54*0.82821)               = 1.289216e8 N/m
#   K_y  = 2*10e6*2.25/1.7 * (2 + 2.5*0.80766)                   = 1.063891e8 N/m
#   K_x  = K_y - 0.2/0.45 * 10e6*2.25*(1 - 0.77778)              = 1.041669e8 N/m
#   K_rx = 10e6/0.7 * 16.078^0.75 * 1.28571^0.25 * (2.4 + 0.38889) = 3.406402e8 N m/rad
#   K_ry = 3*10e6/0.7 * 26.578^0.75 * 1.28571^0.15               = 5.209405e8 N m/rad
#   K_t  = 10e6 * 42.656^0.75 * (4 + 11*0.22222^10)              = 6.676477e8 N m/rad
K_HAND = np.array([1.041669e8, 1.063891e8, 1.289216e8, 3.406402e8, 5.209405e8, 6.676477e8])
CENTRED = FoundationParams(mount_x=0.0, mount_y=0.0)  # CG above the base centre: z, rz uncoupled


def test_gazetas_table1_hand_case():
    k = gazetas_surface_stiffness(G, NU, 4.5, 3.5)
    assert k == pytest.approx(K_HAND, rel=2e-6)
    # long edge along North instead: the same numbers on swapped axes
    assert gazetas_surface_stiffness(G, NU, 3.5, 4.5) == pytest.approx(K_HAND[[1, 0, 2, 4, 3, 5]])


def test_gazetas_square_close_to_equal_area_disc():
    # a square and the disc of equal area have nearly the same vertical stiffness
    k_sq = gazetas_surface_stiffness(G, NU, 2.0, 2.0)[2]  # 2G/(1-nu) * (0.73 + 1.54)
    assert k_sq == pytest.approx(2 * G / 0.7 * 2.27, rel=1e-12)
    assert k_sq == pytest.approx(4 * G * (2 / math.sqrt(math.pi)) / 0.7, rel=0.01)


def test_gazetas_square_torsion_matches_pais_kausel():
    # Pais & Kausel (1988), square of half-width B: K_t = G B^3 (4.25 + 4.06) = 8.31 G B^3
    k_t = gazetas_surface_stiffness(G, NU, 2.0, 2.0)[5]  # 4 G (8/3 B^4)^0.75 = 8.35 G B^3
    assert k_t == pytest.approx(8.31 * G, rel=0.01)


def test_lysmer_disc_hand_values():
    side = math.sqrt(math.pi)  # equal-area radius 1 m
    k = lysmer_stiffness(G, NU, side, side)
    assert equivalent_radii(side, side)[2] == pytest.approx(1.0)
    assert k[2] == pytest.approx(5.714286e7, rel=1e-6)  # 4 G r / (1 - nu)
    assert k[0] == pytest.approx(4.869565e7, rel=1e-6)  # 32 (1 - nu) G r / (7 - 8 nu)


def test_embedment_factor_hand_case():
    # D = d = 1 m, L = 2.25, B = 1.75: A_w = 4*1*(4) = 16 m^2, A_b = 15.75 m^2
    # vertical: (1 + 1/(21*1.75) * (1 + 1.3*0.77778)) * (1 + 0.2*(16/15.75)^(2/3))
    #         = 1.054726 * 1.202111 = 1.267895
    eta = gazetas_embedment_factors(4.5, 3.5, 1.0)
    assert eta[2] == pytest.approx(1.267895, rel=1e-5)
    # torsion: 1 + 1.4 * (1 + 0.77778) * (1/1.75)^0.9 = 1 + 1.4 * 1.77778 * 0.604311 = 2.504081
    assert eta[5] == pytest.approx(2.504081, rel=1e-5)
    assert np.all(gazetas_embedment_factors(4.5, 3.5, 0.0) == 1.0)


def test_modal_table_vertical_closed_form():
    table = Foundation().modal_table()
    r2 = 4.5 * 3.5 / math.pi  # equal-area radius squared
    c_z = 3.4 * r2 * math.sqrt(RHO_S * G) / (1 - NU)  # Lysmer: 3.35651e6 N s/m
    assert table["z"]["stiffness"] == pytest.approx(K_HAND[2], rel=2e-6)
    assert table["z"]["damping"] == pytest.approx(c_z, rel=1e-9)
    assert table["z"]["natural_frequency_hz"] == pytest.approx(6.50812, rel=1e-5)
    zeta = c_z / (2 * math.sqrt(K_HAND[2] * M_TOTAL))
    assert table["z"]["damping_ratio"] == pytest.approx(zeta, rel=2e-6)
    assert json.loads(json.dumps(table)) == table


def test_lysmer_vertical_damping_ratio_closed_form():
    table = Foundation(FoundationParams(stiffness_model="lysmer")).modal_table()
    # Lysmer's analogue: zeta = 0.425 / sqrt(B_z), B_z = (1 - nu) m / (4 rho r^3)
    b_z = (1 - NU) * M_TOTAL / (4 * RHO_S * (4.5 * 3.5 / math.pi) ** 1.5)
    assert table["z"]["damping_ratio"] == pytest.approx(0.425 / math.sqrt(b_z), rel=1e-3)


def test_lysmer_rocking_damping_ratio_closed_form():
    found = Foundation(FoundationParams(stiffness_model="lysmer", mount_x=0.0, mount_y=0.0))
    row = found.modal_table()["rx"]
    r = (4 * 4.5 * 3.5**3 / 12 / math.pi) ** 0.25
    b_r = 3 * (1 - NU) * row["mass"] / (8 * RHO_S * r**5)
    # Richart, Hall & Woods (1970): D_psi = 0.15 / ((1 + B) sqrt(B))
    assert row["damping_ratio"] == pytest.approx(0.15 / ((1 + b_r) * math.sqrt(b_r)), rel=1e-3)


def _run_constant(found, n, **inputs):
    rows = {k: np.tile(v, (n, 1)) for k, v in inputs.items()}
    return found.step(n=n, **rows)


def test_static_vertical_deflection_is_weight_over_stiffness():
    found = Foundation(CENTRED, dt=1 / 400)
    weight = np.array([0.0, 0.0, -1000 * 9.80665])  # a 1 t mass on the CG line
    out = found.step(loads=[(np.tile(weight, (2000, 1)), found.cg)])
    assert out["position"][-1, 2] == pytest.approx(weight[2] / K_HAND[2], rel=1e-6)
    assert np.abs(out["attitude"][-1]).max() < 1e-15


def test_a_load_present_from_the_start_gives_the_static_deflection_at_once():
    found = Foundation(CENTRED, dt=1 / 400)
    weight = np.array([0.0, 0.0, -1000 * 9.80665])
    u = found.inputs(400, loads=[(np.tile(weight, (400, 1)), found.cg)])
    found.settle(u[0])
    out = found.step_inputs(u)
    # no start-up ringing: weight / stiffness from the first sample on, at rest
    np.testing.assert_allclose(out["position"][:, 2], weight[2] / K_HAND[2], rtol=1e-6)
    assert np.abs(out["velocity"]).max() < 1e-15 and np.abs(out["angular_rate"]).max() < 1e-15


def test_static_horizontal_force_and_moment_at_base():
    # force at the base centre P: springs at P take it directly, u = F / K_x, no tilt;
    # moment M_y: tilt M / K_ry (true for the eccentric default table too)
    found = Foundation(dt=1 / 100)
    n = 800
    out = found.step(loads=[(np.tile([5e3, 0.0, 0.0], (n, 1)), np.zeros(3))],
                     moment=np.tile([0.0, 2e4, 0.0], (n, 1)))
    theta_y = 2e4 / K_HAND[4]
    mount = np.array([1.5, 1.0, 2.0])  # lever from P
    expected = np.array([5e3 / K_HAND[0], 0.0, 0.0]) + np.cross([0.0, theta_y, 0.0], mount)
    # tolerance: the hand stiffnesses are rounded to 7 digits
    assert out["attitude"][-1] == pytest.approx([0.0, theta_y, 0.0], abs=2e-6 * theta_y)
    assert out["position"][-1] == pytest.approx(expected, rel=2e-6, abs=1e-14)


def _extrema(x, dt):
    """Times and values of the local extrema of x (parabolic refinement)."""
    i = np.where((np.abs(x[1:-1]) >= np.abs(x[:-2])) & (np.abs(x[1:-1]) > np.abs(x[2:])))[0] + 1
    a, b, c = x[i - 1], x[i], x[i + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return (i + shift) * dt, b - 0.25 * (a - c) * shift


@pytest.mark.parametrize("dof, out_key, col, stiff, inertia, damping", [
    # vertical: m = 77100 kg; C_z (Lysmer) = 3.4 r^2 sqrt(rho G) / (1 - nu)
    (2, "position", 2, K_HAND[2], M_TOTAL, 3.4 * 4.5 * 3.5 / math.pi * math.sqrt(RHO_S * G) / 0.7),
    # torsion: I_z = 75600 (4.5^2 + 3.5^2) / 12 + 400 = 205150 kg m^2;
    # C_t = sqrt(16 G r^3 / 3 * I) / (1 + 2 I / (rho r^5)), r^4 = 2 J / pi, J = 42.65625 m^4
    (5, "attitude", 2, K_HAND[5], 205150.0,
     math.sqrt(16 * G * (2 * 42.65625 / math.pi) ** 0.75 / 3 * 205150.0)
     / (1 + 2 * 205150.0 / (RHO_S * (2 * 42.65625 / math.pi) ** 1.25))),
])
def test_free_vibration_frequency_and_log_decrement(dof, out_key, col, stiff, inertia, damping):
    dt = 1 / 4000
    found = Foundation(CENTRED, dt=dt)
    x0 = np.zeros(12)
    x0[dof] = 1e-3
    found.reset(x0)
    x = found.step(n=2400)[out_key][:, col]
    omega_n = math.sqrt(stiff / inertia)
    zeta = damping / (2 * math.sqrt(stiff * inertia))
    omega_d = omega_n * math.sqrt(1 - zeta**2)
    t_ext, v_ext = _extrema(x, dt)
    # free decay from rest: extrema every pi / omega_d, ratio exp(-zeta omega_n pi / omega_d)
    assert np.diff(t_ext[:3]) == pytest.approx([math.pi / omega_d] * 2, rel=1e-4)
    log_dec = math.log(v_ext[0] / v_ext[2])
    assert log_dec == pytest.approx(2 * math.pi * zeta / math.sqrt(1 - zeta**2), rel=1e-4)


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_harmonic_base_excitation_transfer_function(ratio):
    dt = 1 / 2000
    found = Foundation(CENTRED, dt=dt)
    k, m = K_HAND[2], M_TOTAL
    c = 3.4 * 4.5 * 3.5 / math.pi * math.sqrt(RHO_S * G) / 0.7
    w = ratio * math.sqrt(k / m)
    n_per = round(2 * math.pi / w / dt)
    w = 2 * math.pi / (n_per * dt)  # whole number of samples per period
    t = np.arange(40 * n_per) * dt
    amp = 1e-6
    disp, vel = np.zeros((t.size, 3)), np.zeros((t.size, 3))
    disp[:, 2], vel[:, 2] = amp * np.sin(w * t), amp * w * np.cos(w * t)
    z = found.step(disp, vel)["position"][-10 * n_per:, 2]
    tt = t[-10 * n_per:]
    coef = np.linalg.lstsq(np.column_stack([np.sin(w * tt), np.cos(w * tt)]), z, rcond=None)[0]
    # transmissibility |X/Y| = sqrt(k^2 + (c w)^2) / sqrt((k - m w^2)^2 + (c w)^2)
    expected = math.hypot(k, c * w) / math.hypot(k - m * w**2, c * w)
    # the only approximation is the first-order hold: (pi f dt)^2 / 3 <= 1.4e-4 here
    assert np.hypot(*coef) / amp == pytest.approx(expected, rel=3e-4)


@pytest.mark.parametrize("dt", [1 / 400, 1 / 100])
def test_stable_and_exact_at_coarse_steps(dt):
    found = Foundation(dt=dt)
    assert np.abs(found.lam).max() < 1.0
    n = round(20 / dt)
    out = found.step(loads=[(np.tile([0.0, 0.0, -1e4], (n, 1)), found.cg)])
    reference = Foundation(dt=1 / 1000).step(
        loads=[(np.tile([0.0, 0.0, -1e4], (20000, 1)), found.cg)])
    assert out["position"][-1] == pytest.approx(reference["position"][-1], rel=1e-9)


def test_streaming_two_halves_equal_one_call():
    rng = np.random.default_rng(7)
    u = rng.standard_normal((600, 18)) * np.r_[[1e-6] * 12, [1e3] * 6]
    one, two = Foundation(), Foundation()
    full = one.step_inputs(u)
    first, second = two.step_inputs(u[:300]), two.step_inputs(u[300:])
    for key in full:
        joined = np.vstack([first[key], second[key]])
        assert np.allclose(joined, full[key], rtol=1e-10, atol=1e-12 * np.abs(full[key]).max())


def test_vectorised_matches_per_step_loop():
    rng = np.random.default_rng(8)
    u = rng.standard_normal((500, 18)) * np.r_[[1e-6] * 12, [1e3] * 6]
    fast, slow = Foundation().step_inputs(u), Foundation().step_loop(u)
    for key in fast:
        assert np.allclose(fast[key], slow[key], rtol=1e-9, atol=1e-12 * np.abs(slow[key]).max())


def test_zero_input_gives_exact_zero():
    out = Foundation().step(n=100)
    assert all(np.array_equal(v, np.zeros((100, 3))) for v in out.values())


@pytest.mark.parametrize("kw, name, allowed", [
    ({"shear_modulus": -1e6}, "shear_modulus", "(0, inf)"),
    ({"poisson_ratio": 0.5}, "poisson_ratio", "(0, 0.5)"),
    ({"poisson_ratio": 0.0}, "poisson_ratio", "(0, 0.5)"),
    ({"table_mass": 0.0}, "table_mass", "(0, inf)"),
    ({"length_x": float("nan")}, "length_x", "finite"),
    ({"height": -2.0}, "height", "(0, inf)"),
    ({"soil_density": 0.0}, "soil_density", "(0, inf)"),
    ({"mount_x": 3.0}, "mount_x", "top face"),
    ({"stiffness_model": "winkler"}, "stiffness_model", "gazetas"),
])
def test_invalid_parameters_refused(kw, name, allowed):
    with pytest.raises(ValueError) as err:
        FoundationParams(**kw)
    msg = str(err.value)
    assert name in msg and repr(next(iter(kw.values()))) in msg and allowed in msg


def test_report_table_and_sweep_plot(tmp_path):
    table = foundation_table({})
    assert json.loads(json.dumps(table)) == table
    assert set(table["dofs"]) == {"x", "y", "z", "rx", "ry", "rz"}
    assert table["dofs"]["z"]["stiffness"] == pytest.approx(K_HAND[2], rel=2e-6)
    path = plot_sweep(str(tmp_path / "sweep.png"), edges=np.linspace(2.0, 8.0, 5))
    with open(path, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
