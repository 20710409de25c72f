"""The ``wbc`` logger records the defaults chosen for a robot without a profile, infeasible and
refused ticks (rate-limited in loops, with a count), clipped torques and bad states.

On main nothing was logged: 0 records from the ``wbc`` logger at DEBUG for a robot without a
profile, an infeasible QP or a NaN state.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

import wbc
from wbc._log import TickLog
from wbc.controller import WholeBodyController
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, PostureTask
from wbc.tasks.contact import PointContact


class _Clock:
    """A settable time source for the rate limit (no timed asserts)."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _wbc_records(caplog, level=logging.DEBUG):
    return [r for r in caplog.records if r.name.startswith("wbc") and r.levelno >= level]


def test_a_robot_without_a_profile_logs_the_defaults_chosen(caplog):
    caplog.set_level(logging.DEBUG, logger="wbc")
    wbc.load_robot("hyq")  # example-robot-data, no shipped profile
    recs = [r for r in _wbc_records(caplog) if r.name == "wbc.model"]
    assert len(recs) == 1 and recs[0].levelno == logging.INFO, [r.getMessage() for r in recs]
    assert "'hyq' has no profile" in recs[0].getMessage() and "limits from the model" in recs[0].getMessage()
    caplog.clear()
    wbc.load_robot("solo12")  # a profile: no default chosen, nothing said
    assert not [r for r in _wbc_records(caplog) if r.name == "wbc.model"]


@pytest.fixture()
def solo12():
    r = wbc.load_robot("solo12")
    q, v = r.standing_configuration(), np.zeros(r.nv)
    r.update(q, v)
    return r, q, v


def _balance(r, **kw):
    com = ComTask(r, kp=50.0)
    com.set_target_from_robot(r)
    contacts = [PointContact(f, r, mu=0.8) for f in r.profile.feet]
    return InverseDynamics(r, Stack([[com], [PostureTask(r, kp=10.0)]]), contacts, **kw)


def test_infeasible_ticks_in_a_loop_give_one_warning_per_second_with_a_count(solo12, caplog):
    r, q, v = solo12
    r.tau_limit[:] = 1e-3  # cannot hold the weight (the fixture's robot is this test's own)
    form = _balance(r)
    clock = _Clock()
    form._log.clock = clock
    caplog.set_level(logging.DEBUG, logger="wbc")
    for _ in range(20):  # 20 ticks within one second of the clock
        r.update(q, v)
        assert form.solve().status == "infeasible"
        clock.t += 0.01
    recs = _wbc_records(caplog, logging.WARNING)
    assert len(recs) == 1 and recs[0].name == "wbc.solver", [x.getMessage() for x in recs]
    assert "QP infeasible" in recs[0].getMessage() and "worst row group" in recs[0].getMessage()
    clock.t += 1.0
    r.update(q, v)
    form.solve()
    recs = _wbc_records(caplog, logging.WARNING)
    assert len(recs) == 2 and "(19 more like it in the last 1.2 s)" in recs[1].getMessage(), recs[1].getMessage()


def test_refused_input_and_a_bad_state_are_logged(solo12, caplog):
    r, q, v = solo12
    form = _balance(r)
    ctl = WholeBodyController(r, form)
    caplog.set_level(logging.DEBUG, logger="wbc")
    bad = q.copy()
    bad[3] = np.nan
    out = ctl.compute(0.0, bad, v)
    assert out.status == "failed"
    recs = _wbc_records(caplog, logging.WARNING)
    assert len(recs) == 1 and recs[0].name == "wbc.controller" and "bad state refused" in recs[0].getMessage()
    caplog.clear()
    r.update(q, v)
    com = form.stack.levels[0].tasks[0]
    with com.edit_references() as (target, _, _):
        target[0] = np.nan  # a NaN reference: the solve refuses it, naming the task
    assert form.solve().status == "failed"
    recs = _wbc_records(caplog, logging.WARNING)
    assert len(recs) == 1 and "input refused" in recs[0].getMessage() and com.name in recs[0].getMessage()


def test_clipped_torques_are_logged_at_debug(solo12, caplog):
    r, q, v = solo12
    ctl = WholeBodyController(r, _balance(r, torque_limits=False))
    r.tau_limit[:] = 0.05  # below what standing needs: the QP (no torque rows) exceeds them
    caplog.set_level(logging.DEBUG, logger="wbc")
    out = ctl.compute(0.0, q, v)
    assert out.status == "degraded" and np.all(np.abs(out.tau) <= 0.05)
    recs = [x for x in _wbc_records(caplog) if x.name == "wbc.controller"]
    assert len(recs) == 1 and recs[0].levelno == logging.DEBUG and "torques clipped" in recs[0].getMessage()


def test_nothing_is_counted_or_formatted_when_the_level_is_off(caplog):
    caplog.set_level(logging.WARNING, logger="wbc")
    log = TickLog("wbc.test", clock=_Clock())
    assert not log.record(logging.DEBUG, "k", "never %s", "shown")
    assert log._held == {} and log._last == {}
    assert log.record(logging.WARNING, "k", "shown")


def test_the_cli_shows_the_records_by_verbosity(capsys):
    """``wbc info hyq``: the default chosen for a robot without a profile is an INFO record,
    shown by default and hidden by ``-q`` (warnings only)."""
    from wbc.cli import main

    assert main(["info", "hyq"]) == 0
    err = capsys.readouterr().err
    assert "robot 'hyq' has no profile" in err, err
    assert main(["info", "hyq", "-q"]) == 0
    assert "has no profile" not in capsys.readouterr().err
    root = logging.getLogger("wbc")  # (undo the CLI's logging set-up for the tests that follow)
    for h in [h for h in root.handlers if not isinstance(h, logging.NullHandler)]:
        root.removeHandler(h)
    root.propagate, root.level = True, logging.NOTSET


def test_a_tick_solved_by_a_fallback_is_logged_at_debug(caplog):
    """quadprog needs a definite Hessian; a 3-row task on the 6-joint ur5 with no tie-break gives a
    semidefinite one: the plan's solver falls back to DAQP, and says so."""
    from wbc.formulations.idk import IKSolver
    from wbc.tasks import FramePositionTask

    r = wbc.load_robot("ur5")
    r.update(r.q0, np.zeros(r.nv))
    t = FramePositionTask("tool0", r, gain=2.0)
    t.set_target(r.frame_position("tool0") + np.array([0.01, 0.0, 0.0]))
    ik = IKSolver(r, Stack([[t]]), backend="qpsolvers:quadprog", damping=0.0, limits=False)
    caplog.set_level(logging.DEBUG, logger="wbc")
    res = ik.solve(0.01)
    assert res.status == "solved" and res.method == "qpsolvers:quadprog>daqp"
    recs = [x for x in _wbc_records(caplog) if x.name == "wbc.solver"]
    assert len(recs) == 1 and recs[0].levelno == logging.DEBUG, [x.getMessage() for x in recs]
    assert "by a fallback (qpsolvers:quadprog>daqp)" in recs[0].getMessage()
