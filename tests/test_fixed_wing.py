import numpy as np
import pytest

from wbc.systems.fixed_wing import (Aircraft, GimbalLockError, TrimError, TurnAutopilot, air_data, dynamics,
                                    fit_circle, forces_and_moments, min_speed, simulate, trim_level, trim_turn,
                                    turn_radius, turn_rate)

AC = Aircraft()


def test_trim_level_residuals_zero():
    tr = trim_level(25.0, AC)
    assert np.abs(tr.residual).max() < 1e-9
    xd = dynamics(tr.state, tr.controls, ac=AC)
    assert np.abs(xd[:9]).max() < 1e-9            # no accelerations, constant attitude
    assert np.allclose(xd[9:], [25.0, 0, 0])      # flies north at V, level
    assert tr.theta == pytest.approx(tr.alpha)     # gamma = 0 -> theta = alpha (docs/theory.md §11.2)
    assert 0 < tr.controls[3] < 1 and tr.alpha < AC.alpha_stall


@pytest.mark.parametrize("phi_deg", [20.0, 30.0, 45.0])
def test_trim_turn_residuals_and_lift(phi_deg):
    phi = np.radians(phi_deg)
    V = 25.0
    tr = trim_turn(V, phi, AC)
    assert np.abs(tr.residual).max() < 1e-9
    assert abs(tr.side_force) < 1e-6 and abs(tr.beta) < 1e-9        # coordinated: Y = 0
    W = AC.mass * AC.g
    # exact vertical balance with the thrust component, and the textbook L = mg/cos(phi)
    assert tr.lift + tr.thrust * np.sin(tr.alpha - AC.eps) == pytest.approx(W / np.cos(phi), rel=1e-9)
    assert tr.lift == pytest.approx(W / np.cos(phi), rel=0.02)
    assert tr.turn_rate == pytest.approx(turn_rate(V, phi))
    xd = dynamics(tr.state, tr.controls, ac=AC)
    assert np.abs(xd[:8]).max() < 1e-9
    assert xd[8] == pytest.approx(AC.g * np.tan(phi) / V, rel=1e-9)   # psi_dot
    assert np.linalg.norm(xd[9:11]) == pytest.approx(V, rel=1e-9)     # horizontal speed V
    assert abs(xd[11]) < 1e-9                                          # level


def test_min_speed_grows_with_bank():
    V0 = min_speed(0.0, AC)
    assert V0 == pytest.approx(np.sqrt(2 * AC.mass * AC.g / (AC.rho * AC.S * AC.CL_max)))
    for phi in np.radians([15, 30, 45, 60]):
        assert min_speed(phi, AC) == pytest.approx(V0 * np.sqrt(1 / np.cos(phi)))
    # trimming well below V_min(phi) is refused
    with pytest.raises(TrimError):
        trim_turn(0.8 * min_speed(np.radians(45), AC), np.radians(45), AC)


def test_forces_match_seed_translation_equations():
    rng = np.random.default_rng(3)
    x = np.r_[24.0, 1.0, 2.0, rng.normal(scale=0.1, size=3), 0.2, 0.1, 0.3, 0, 0, 0]
    c = (0.02, -0.05, 0.01, 0.5)
    fm = forces_and_moments(x, c, ac=AC)
    a = fm["alpha"]
    F = fm["F"]
    assert F[0] == pytest.approx(fm["T"] * np.cos(AC.eps) - fm["D"] * np.cos(a) + fm["L"] * np.sin(a))
    assert F[2] == pytest.approx(fm["T"] * np.sin(AC.eps) - fm["D"] * np.sin(a) - fm["L"] * np.cos(a))
    assert F[1] == pytest.approx(fm["Y"])
    # wind: a uniform wind changes ground speed but not the air data
    wind = np.array([3.0, -2.0, 0.5])
    from wbc.systems.multirotor import rot_zyx
    x2 = x.copy()
    x2[:3] += rot_zyx(*x[6:9]).T @ wind
    assert np.allclose(air_data(x2, wind)[:3], air_data(x)[:3])


def test_gimbal_lock_raises():
    x = np.r_[25.0, 0, 0, 0, 0.1, 0, 0.0, np.pi / 2, 0, 0, 0, 0]
    with pytest.raises(GimbalLockError, match="gimbal lock"):
        dynamics(x, (0, 0, 0, 0.5), ac=AC)


@pytest.mark.slow
@pytest.mark.parametrize("phi_deg", [30.0])
def test_simulated_coordinated_turn_matches_closed_form(phi_deg):
    phi = np.radians(phi_deg)
    V = 25.0
    ap = TurnAutopilot(AC, V_c=V, bank_c=0.0, h_c=0.0)
    x0 = trim_level(V, AC).state
    ap.set_turn(V, phi, h_c=0.0)                 # roll in from straight and level
    t, X, _ = simulate(x0, ap, 60.0, 0.01, ac=AC)
    k = t > 30.0
    _, R = fit_circle(X[k][:, 9:11])
    rate = np.polyfit(t[k], np.unwrap(X[k][:, 8]), 1)[0]
    Vs = np.array([air_data(x)[0] for x in X[k]])
    betas = np.array([air_data(x)[2] for x in X[k]])
    assert R == pytest.approx(turn_radius(V, phi), rel=0.02)
    assert R == pytest.approx(V**2 / (AC.g * np.tan(phi)), rel=0.02)
    assert rate == pytest.approx(AC.g * np.tan(phi) / V, rel=0.02)
    assert np.abs(Vs - V).max() < 0.25
    assert np.abs(X[k][:, 11]).max() < 1.0        # altitude held within 1 m
    assert np.abs(betas).max() < np.radians(0.5)  # coordinated
    # and the transient from wings level was stable
    assert np.all(np.abs(X[:, 6]) < np.radians(45))


# ---------------------------------------------------------------- `wbc run fly_bank` (systems runner)
@pytest.mark.slow
def test_simulate_system_fly_bank_radius_and_outputs(tmp_path):
    import json
    import tomllib

    from wbc.scenario import scenario_path
    from wbc.systems.runner import is_system_robot, simulate_system

    sc = tomllib.loads(scenario_path("fly_bank").read_text())
    assert sc["robot"] == "aerosonde" and is_system_robot("aerosonde")
    sc["gains"]["fit_after"] = 12.0                       # short run: steady window 12-25 s
    s = simulate_system(sc, duration=25.0, out_dir=tmp_path, progress=False)
    V, phi = 25.0, np.radians(30.0)
    assert s["system"] == "fixed_wing"
    assert s["turn_radius_closed_form_m"] == pytest.approx(V**2 / (AC.g * np.tan(phi)))
    assert s["turn_radius_m"] == pytest.approx(s["turn_radius_closed_form_m"], rel=0.02)   # measured 1e-4
    assert abs(s["turn_rate_rel_error"]) < 0.02
    assert s["turn_rate_closed_form_deg_s"] == pytest.approx(np.degrees(AC.g * np.tan(phi) / V))
    assert s["max_altitude_error_m"] < 1.0 and s["max_airspeed_error_m_s"] < 0.25
    assert s["max_sideslip_deg"] < 0.5
    for f in ("playback.html", "plots.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 1000
    assert json.loads((tmp_path / "summary.json").read_text())["turn_radius_m"] == pytest.approx(s["turn_radius_m"])
    assert "data-wbc-commands" in (tmp_path / "playback.html").read_text()


def test_simulate_system_fixed_wing_bad_input():
    from wbc.errors import ConfigError
    from wbc.systems.runner import simulate_system

    base = {"name": "x", "robot": "aerosonde", "duration": 5.0, "gains": {"bank_deg": 30.0}}
    with pytest.raises(ConfigError, match="unknown"):
        simulate_system({**base, "gains": {"waypoints": []}}, progress=False)
    with pytest.raises(ConfigError, match="not an aircraft"):
        simulate_system({**base, "robot": "hector", "gains": {"system": "fixed_wing"}}, progress=False)
    with pytest.raises(ConfigError, match="trim"):
        simulate_system({**base, "gains": {"airspeed": 8.0, "bank_deg": 45.0}}, progress=False)
    with pytest.raises(ConfigError, match="bank_deg"):
        simulate_system({**base, "gains": {"bank_deg": 85.0}}, progress=False)


def test_aircraft_model_pose_matches_state():
    import pinocchio as pin

    from wbc.systems.multirotor import rot_zyx
    from wbc.systems.runner import _aircraft_q, aircraft_model

    model, vm = aircraft_model(AC)
    assert model.nq == 7 and vm.ngeoms == 5
    x = np.r_[25.0, 0, 0, 0, 0, 0, 0.3, 0.1, 0.7, 10.0, 20.0, -50.0]
    q = _aircraft_q(x)[0]
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    M = data.oMi[1]
    assert np.allclose(M.translation, [10.0, -20.0, 50.0])            # (N, -E, h)
    P = np.diag([1.0, -1.0, -1.0])
    assert np.allclose(M.rotation @ [1, 0, 0], P @ rot_zyx(0.3, 0.1, 0.7) @ [1, 0, 0])   # nose direction
