"""LabEnvironment: config validation, zero ideal lab, streaming, wiring of sources and loads."""

import math

import numpy as np
import pytest

from lab_env_node.environment import DEFAULTS, LabEnvironment

OUTPUT_KEYS = {"ground_displacement", "ground_velocity", "ground_acceleration", "attitude",
               "angular_rate", "angular_acceleration", "position", "velocity", "acceleration"}
ALL_OFF = {"ground.road.enabled": False, "ground.subway.enabled": False}
ROAD_ONLY = {"ground.subway.enabled": False}
# Gazetas (1991) hand values for Table 1 (see test_env_foundation.py)
K_X, K_RY, K_T = 1.041669e8, 5.209405e8, 6.676477e8


def test_everything_off_is_exactly_zero():
    env = LabEnvironment(ALL_OFF, dt=1 / 100)
    rates = np.full((50, 3), 1.0)
    for _ in range(2):
        out = env.step(50, gimbal_angles=rates, gimbal_rates=rates)  # unbalance disabled
        assert set(out) == OUTPUT_KEYS
        for value in out.values():
            assert value.shape == (50, 3) and value.dtype == np.float64
            assert np.array_equal(value, np.zeros((50, 3)))


def test_defaults_run_and_stream_consistently():
    a, b = LabEnvironment({}, 1 / 400), LabEnvironment({}, 1 / 400)
    whole = a.step(400)
    halves = [b.step(200), b.step(200)]
    for key, value in whole.items():
        joined = np.vstack([h[key] for h in halves])
        assert np.allclose(joined, value, rtol=1e-9, atol=1e-12 * np.abs(value).max())
    assert np.abs(whole["acceleration"]).max() > 0.0
    assert b.time == pytest.approx(1.0)


def test_truck_at_the_lab_matches_eq1():
    env = LabEnvironment({**ROAD_ONLY, "ground.road.velocity": [0.0, 0.0]}, 1 / 400)
    vz = env.step(160)["ground_velocity"][:, 2]  # 0.4 s: common period of the band lines
    # eq (1) by hand: 0.04 mm/s * 40^-1.1 = 6.915e-4 mm/s (paper: ~6.9e-4 mm/s)
    assert math.sqrt(2 * np.mean(vz**2)) == pytest.approx(6.915e-7, rel=1e-3)


def test_coarse_and_fine_rates_agree():
    # automatic sub-stepping keeps dt = 1/100 s as accurate as 1/400 s
    coarse, fine = LabEnvironment({}, 1 / 100), LabEnvironment({}, 1 / 400)
    assert coarse.substeps == 60 and fine.substeps == 15  # 60 Hz * dt / 0.01
    fine = LabEnvironment({"substeps": 50}, 1 / 400)  # internal 1/20000 s reference
    c, f = coarse.step(300), fine.step(1200)
    for key in ("position", "attitude", "acceleration", "ground_velocity"):
        scale = np.abs(f[key]).max()
        assert np.abs(c[key] - f[key][::4]).max() < 2e-4 * scale


def test_unbalance_quasi_static_deflection():
    # slow rotation (40 deg/s << first mode ~5 Hz): response is the static one.
    # F = m r w^2 = 16 * 0.2 * 0.69813^2 = 1.5596 N along +x at angle 0, applied at the mount
    # (1.5, 1.0, 2.0) from the base centre P. Springs at P: u_P = F / K, tilt = (r x F) / K_r:
    # mount x = F_x (1/K_x + 4/K_ry + 1/K_t) - 1.5 F_y / K_t, F = F (cos a, sin a, 0)
    cfg = {**ALL_OFF, "loads.unbalance.enabled": True, "loads.unbalance.center_height": 0.0}
    env = LabEnvironment(cfg, dt=1 / 400)
    rate = math.radians(40.0)
    n = 400 * 18  # two full turns
    t = np.arange(n) / 400
    out = env.step(n, gimbal_angles=rate * t, gimbal_rates=np.full(n, rate))
    force = 16 * 0.2 * rate**2
    expected = force * math.hypot(1 / K_X + 4 / K_RY + 1 / K_T, 1.5 / K_T)
    turn = round(2 * math.pi / rate * 400)
    last = out["position"][-turn:, 0]
    assert last.max() == pytest.approx(expected, rel=5e-3)
    assert out["attitude"][-turn:, 1].max() == pytest.approx(2 * force / K_RY, rel=5e-3)


def test_walking_person_excites_step_harmonics():
    env = LabEnvironment({**ALL_OFF, "loads.walking.enabled": True}, dt=1 / 220)
    out = env.step(2200)  # 10 s
    az = out["acceleration"][:, 2]
    spec = np.abs(np.fft.rfft(az - az.mean()))
    freq = np.fft.rfftfreq(az.size, 1 / 220)
    # the strongest line is a step harmonic; walking to and fro modulates it into sidebands
    # (the load's point moves), so allow the 0.2 Hz of the nearest sideband at 10 s / 0.1 Hz
    peak = freq[np.argmax(spec)]
    assert min(abs(peak - h) for h in (2.2, 4.4, 6.6)) <= 0.2 + 1e-9
    assert np.abs(out["position"][:, 2]).max() > 0.0


@pytest.mark.parametrize("cfg, key", [
    ({"ground.road.speed": 3.0}, "ground.road.speed"),
    ({"soil.poisson_ratio": 0.7}, "soil.poisson_ratio"),
    ({"soil.shear_modulus": -1.0}, "soil.shear_modulus"),
    ({"table.mass": 0.0}, "table.mass"),
    ({"ground.road.band": [15.0, 5.0]}, "ground.road.band"),
    ({"ground.road.enabled": "yes"}, "ground.road.enabled"),
    ({"foundation.height": float("nan")}, "foundation.height"),
    ({"table.mount_offset": [3.0, 0.0]}, "table.mount_offset"),
    ({"table.inertia": [1.0, 2.0]}, "table.inertia"),
    ({"ground.band_lines": 2.5}, "ground.band_lines"),
    ({"foundation.stiffness_model": "winkler"}, "foundation.stiffness_model"),
    ({"loads.walking.vertical_phases": [0.0]}, "loads.walking.vertical_phases"),
])
def test_from_config_refuses_bad_keys_and_values(cfg, key):
    with pytest.raises(ValueError) as err:
        LabEnvironment.from_config(cfg)
    assert key in str(err.value)
    if key in DEFAULTS:
        assert repr(cfg[key]) in str(err.value)


def test_bad_time_step_refused():
    with pytest.raises(ValueError, match="dt"):
        LabEnvironment({}, dt=0.0)


def test_drive_reaction_twists_the_block_by_moment_over_torsion_stiffness():
    # the outer drive spinning up at 1 rad/s^2 (J = 50 kg m^2): M_z = -50 N m; once the
    # torsion mode has died out the block stands twisted by M / K_t (Gazetas, Table 1)
    env = LabEnvironment({**ALL_OFF, "loads.reaction.enabled": True}, dt=1 / 400)
    n = 800
    t = np.arange(n) / 400
    angles = np.stack([0.5 * t**2, np.zeros(n), np.zeros(n)], -1)
    rates = np.stack([t, np.zeros(n), np.zeros(n)], -1)
    out = env.step(n, angles, rates, np.tile([1.0, 0.0, 0.0], (n, 1)))
    assert out["attitude"][-1, 2] == pytest.approx(-50.0 / K_T, rel=1e-3)
