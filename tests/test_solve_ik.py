"""wbc.solve_ik (the Pink / mink-style entry): the tasks given are the tasks solved.

On main, ``solve_ik(robot, tasks, dt, solver=ik)`` ignored ``tasks`` and solved the solver's own
stack (a qdot 0.86 away on the panda below); now the combination is refused with an InputError,
and the kept-solver loop is ``solve_ik(robot, None, dt, solver=ik)``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.stack import Stack
from wbc.tasks import FramePositionTask


@pytest.fixture(scope="module")
def panda():
    r = wbc.load_robot("panda")
    q = r.q0.copy()
    r.update(q, np.zeros(r.nv))
    return r


def _reach(r, target, gain=2.0):
    t = FramePositionTask(r.profile.end_effector, r, gain=gain)
    t.set_target(np.asarray(target, dtype=float))
    return t


def _pinocchio_qdot(r, target, gain):
    """The minimum-norm qdot of J qdot = gain (r* - r), J the world-aligned position Jacobian
    of the end effector, from Pinocchio directly."""
    data = r.model.createData()
    fid = r.model.getFrameId(r.profile.end_effector)
    pin.computeJointJacobians(r.model, data, r.q0)
    pin.updateFramePlacements(r.model, data)
    J = pin.getFrameJacobian(r.model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    e = np.asarray(target) - data.oMf[fid].translation
    return np.linalg.pinv(J) @ (gain * e)


def test_solve_ik_solves_the_tasks_it_is_given(panda):
    target = [0.45, 0.1, 0.5]
    qdot = wbc.solve_ik(panda, [_reach(panda, target)], 0.01, limits=False)
    ref = _pinocchio_qdot(panda, target, 2.0)
    # measured 7.3e-11 (|qdot| 0.71; the 1e-6 tie-break damps the minimum-norm solution)
    assert np.abs(qdot - ref).max() < 5e-10


def test_a_kept_solver_with_other_tasks_is_refused(panda):
    ik = IKSolver(panda, Stack([[_reach(panda, [0.3, -0.2, 0.6])]]), limits=False)
    other = [_reach(panda, [0.45, 0.1, 0.5])]
    with pytest.raises(InputError, match="solves its own stack"):
        wbc.solve_ik(panda, other, 0.01, solver=ik)
    with pytest.raises(InputError, match="damping given with solver="):
        wbc.solve_ik(panda, None, 0.01, solver=ik, damping=1e-3)
    ur5 = wbc.load_robot("ur5")
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    with pytest.raises(InputError, match="built for robot 'panda'"):
        wbc.solve_ik(ur5, None, 0.01, solver=ik)


def test_the_kept_solver_loop_steps_its_own_stack_without_recompiling(panda):
    target = [0.3, -0.2, 0.6]
    task = _reach(panda, target)
    ik = IKSolver(panda, Stack([[task]]), limits=False)
    q1 = wbc.solve_ik(panda, None, 0.01, solver=ik)
    plan = ik.plan
    q2 = wbc.solve_ik(panda, ik.stack, 0.01, solver=ik)
    q3 = wbc.solve_ik(panda, [task], 0.01, solver=ik)  # the same task objects: accepted
    assert ik.plan is plan  # compiled once
    ref = _pinocchio_qdot(panda, target, 2.0)
    for q in (q1, q2, q3):
        assert np.abs(q - ref).max() < 5e-10

