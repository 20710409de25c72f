"""Mobile manipulator (PX, PY, RZ base + arm): the no-slip rows as the hard first level of IDK."""
import numpy as np
import pytest

from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.stack import Stack
from wbc.systems.mobile_manipulator import MobileManipulatorIK, build_mobile_manipulator, lateral_velocity_of
from wbc.systems.wheeled import circle_reference
from wbc.tasks import FramePositionTask, PostureTask


@pytest.fixture(scope="module", params=["ur5", "3link"])
def robot(request):
    return build_mobile_manipulator(request.param)


def _reach_stack(r, offset):
    r.update(r.q0, np.zeros(r.nv))
    tgt = r.frame_position(r.ee_frame) + np.asarray(offset)
    ee = FramePositionTask(r.ee_frame, r, gain=2.0, target=tgt)
    return Stack([[ee], [PostureTask(r, joints=r.joint_names[3:], gain=1.0)]]), tgt


@pytest.mark.slow
def test_reach_far_target_without_slip(robot):
    st, tgt = _reach_stack(robot, [1.5, 1.0, -0.1])  # beyond the arm's reach: the base must drive
    L = MobileManipulatorIK(robot, st).run(robot.q0, 8.0, dt=0.01)
    robot.update(L["q_final"], np.zeros(robot.nv))
    assert np.linalg.norm(robot.frame_position(robot.ee_frame) - tgt) < 1e-3
    # every step; the hard level holds to the QP tolerance (1e-9: DAQP's primal_tol, the reference
    # hierarchy's eps_abs), not to rounding: 4.5e-11 on the DAQP ticks, 1.03e-9 on the one tick of 800
    # the reference hierarchy solved (a degenerate held set DAQP and ProxSuite declared infeasible)
    assert np.abs(L["lateral"]).max() < 2e-9
    assert np.linalg.norm(L["q_final"][:2]) > 0.8 and abs(L["q_final"][2]) > 0.2  # it drove and turned


def test_plain_ik_would_slip(robot):
    st, _ = _reach_stack(robot, [0.0, 1.5, 0.0])  # sideways target
    robot.update(robot.q0, np.zeros(robot.nv))
    qd = IKSolver(robot, st).solve(0.01).qdot
    assert abs(lateral_velocity_of(robot, robot.q0, qd)) > 0.05
    qd = MobileManipulatorIK(robot, st).solve(0.01).qdot
    assert abs(lateral_velocity_of(robot, robot.q0, qd)) < 1e-12


@pytest.mark.slow
def test_base_trajectory_tracking(robot):
    mm = MobileManipulatorIK(robot, Stack([[PostureTask(robot, joints=robot.joint_names[3:], gain=1.0)]]))
    q0 = robot.q0.copy()
    q0[:3] = [0.1, -0.1, 0.2]

    def on_step(t, s):
        s.set_base_reference(*circle_reference(t, 1.0, 0.5))
    L = mm.run(q0, 12.0, dt=0.01, on_step=on_step)
    err = np.array([np.linalg.norm(q[:2] - circle_reference(t, 1.0, 0.5)[0][:2]) for t, q in zip(L["t"], L["q"])])
    assert err[0] > 0.1 and err[L["t"] > 6].max() < 0.01
    assert np.abs(L["lateral"]).max() < 1e-12
    with pytest.raises(InputError, match="finite"):
        mm.set_base_reference([0, np.nan, 0], 0.5, 0.5)


def test_bad_arm():
    with pytest.raises(InputError, match="arm"):
        build_mobile_manipulator("kuka")
