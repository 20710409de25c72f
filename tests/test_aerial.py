"""Multirotors in MuJoCo: the docs/theory.md §11.1 cascaded controller and the whole-body QP
(ActuatedInverseDynamics: M udot + h = B(q) u, 0 <= w^2 <= w_max^2) on the same tasks."""
import numpy as np
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.actuated import (ActuatedInverseDynamics, actuation_map, make_thrusters, thruster_map,
                                       thrusters_from_profile)
from wbc.stack import Stack
from wbc.systems.aerial import (CascadedFlightController, WholeBodyFlightController, fly, multirotor_from_robot,
                                step_metrics)
from wbc.systems.multirotor import GimbalLockError, Multirotor


@pytest.fixture(scope="module")
def hector():
    return wbc.load_robot("hector")


def test_thruster_map_matches_seed_allocation(hector):
    th = thrusters_from_profile(hector)
    hector.update(hector.q0, np.zeros(6))
    B = thruster_map(hector, th)
    A = Multirotor.from_example_robot_data("hector").allocation_matrix()  # FRD: [U1, roll, pitch, yaw]
    assert np.allclose(B[:2], 0)
    assert np.allclose(B[2], A[0])            # thrust along +z (FLU) = -z (FRD)
    assert np.allclose(B[3], A[1])            # roll about x (shared)
    assert np.allclose(B[4], -A[2])           # pitch: y_FLU = -y_FRD
    assert np.allclose(B[5], -A[3])           # yaw: z_FLU = -z_FRD
    mr = multirotor_from_robot(hector, th)
    assert np.allclose(mr.allocation_matrix(), A)


@pytest.mark.slow
def test_thruster_map_aerial_manipulator_and_errors():
    r = wbc.load_robot("borinot")
    th = thrusters_from_profile(r)
    r.update(r.q0, np.zeros(r.nv))
    B = actuation_map(r, th)
    assert B.shape == (8, 6) and np.allclose(B[6:, :4], 0) and np.allclose(B[6:, 4:], np.eye(2))
    with pytest.raises(InputError, match="spin"):
        make_thrusters(r, positions=[[0.1, 0, 0]], spin=[1, 1], b=1e-5, d=1e-7, w_max=100.0)
    with pytest.raises(InputError, match="exactly one"):
        make_thrusters(r, spin=[1], b=1e-5, d=1e-7, w_max=100.0)
    with pytest.raises(InputError, match="positive"):
        make_thrusters(r, positions=[[0.1, 0, 0]], spin=[1], b=0.0, d=1e-7, w_max=100.0)
    with pytest.raises(InputError, match="u_lo > u_hi"):
        ActuatedInverseDynamics(r, Stack(), B, np.ones(6), np.zeros(6))
    with pytest.raises(InputError, match=r"\(nv=8"):
        ActuatedInverseDynamics(r, Stack(), np.zeros((6, 4)), 0, 1)


def test_qp_hover_allocation_and_bounds(hector):
    th = thrusters_from_profile(hector)
    hector.update(np.array([0, 0, 1.0, 0, 0, 0, 1]), np.zeros(6))
    ctl = WholeBodyFlightController(hector, th)
    w2, tau = ctl(hector.q, hector.v, [0, 0, 1.0], 0.0)
    assert tau.size == 0
    assert np.allclose(w2, hector.mass * 9.81 / (4 * th.b), rtol=1e-6)
    assert np.abs(ctl.last.udot).max() < 1e-8
    # a 10 g climb demand saturates every rotor at w_max^2, never beyond
    w2, _ = ctl(hector.q, hector.v, [0, 0, 30.0], 0.0)
    assert np.all(w2 <= th.w_max**2 * (1 + 1e-9)) and np.allclose(w2, th.w_max**2, rtol=1e-6)


def _step(axis):
    def sp(t):
        p, yaw = np.array([0.0, 0.0, 1.0]), 0.0
        if t >= 0.5:
            if axis < 3:
                p[axis] += 1.0
            else:
                yaw = np.pi / 2
        return p, yaw
    return sp


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["cascaded", "qp"])
@pytest.mark.parametrize("axis", [0, 1, 2, 3], ids=["x", "y", "z", "yaw"])
def test_step_response_overshoot(hector, kind, axis):
    ctl = (CascadedFlightController if kind == "cascaded" else WholeBodyFlightController)(hector)
    L = fly(hector, ctl, _step(axis), 4.5)
    y = L["p"][:, axis] if axis < 3 else L["rpy"][:, 2]
    y0 = 1.0 if axis == 2 else 0.0
    y1 = y0 + (1.0 if axis < 3 else np.pi / 2)
    m = step_metrics(L["t"], y, y0, y1, 0.5)
    assert m["overshoot"] <= 0.10, m
    assert m["settling_time_s"] < 3.0, m
    assert m["final_error"] < 0.02 * abs(y1 - y0), m
    # the other axes stay put
    other = [i for i in range(3) if i != axis]
    assert np.abs(L["p"][:, other] - np.array([0, 0, 1.0])[other]).max() < 0.02
    assert L["thrust_clips"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["cascaded", "qp"])
def test_iris_hover(kind):
    r = wbc.load_robot("iris")
    ctl = (CascadedFlightController if kind == "cascaded" else WholeBodyFlightController)(r)
    L = fly(r, ctl, lambda t: (np.array([0.3, -0.2, 1.5]), 0.0), 2.0)
    assert np.linalg.norm(L["p"] - [0.3, -0.2, 1.5], axis=1).max() < 5e-3


def test_gimbal_lock_detected_not_divided(hector):
    q = np.array([0, 0, 1.0, 0, np.sin(np.pi / 4), 0, np.cos(np.pi / 4)])  # pitch exactly 90 deg
    with pytest.raises(GimbalLockError, match="gimbal lock"):
        CascadedFlightController(hector)(q, np.zeros(6), [0, 0, 1.0], 0.0)
    w2, _ = WholeBodyFlightController(hector)(q, np.zeros(6), [0, 0, 1.0], 0.0)  # log3 error: no singularity
    assert np.all(np.isfinite(w2))


@pytest.mark.slow
def test_aerial_manipulator_qp_moves_arm_and_holds_base():
    r = wbc.load_robot("borinot")
    ctl = WholeBodyFlightController(r)
    ctl.posture.set_target([0.8, -0.6])
    L = fly(r, ctl, lambda t: (np.array([0, 0, 1.0]), 0.0), 3.0)
    assert np.allclose(L["q"][-1, 7:], [0.8, -0.6], atol=1e-2)
    assert np.linalg.norm(L["p"] - [0, 0, 1.0], axis=1).max() < 0.02


@pytest.mark.slow
def test_simulate_system_writes_outputs(tmp_path):
    from wbc.systems.runner import is_system_robot, simulate_system

    assert is_system_robot("hector") and not is_system_robot("solo12")
    sc = {"name": "hover", "robot": "hector", "gains": {"controller": "cascaded", "start": [0, 0, 1.0],
                                                        "waypoints": [[0.2, 0, 0, 1.5, 0]]}}
    s = simulate_system(sc, None, 1.0, tmp_path, progress=False)
    assert s["steps"][0]["axis"] == "z" and s["thrust_clips"] == 0
    for f in ("playback.html", "plots.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    from wbc.errors import ConfigError

    with pytest.raises(ConfigError, match="controller"):
        simulate_system({"gains": {"controller": "pid"}}, "hector", 0.1, None, progress=False)
    with pytest.raises(ConfigError, match="actuation"):
        simulate_system({}, "solo12", 0.1, None, progress=False)
