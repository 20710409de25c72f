"""What a gait can follow under the MPC planner: the stride a leg can reach.

During a stance of ``T_st = d T`` the hip moves ``|v_hip| T_st`` over the planted foot, with
``|v_hip| <= |(vx, vy)| + |wz| r_hip`` (r_hip: the hip's horizontal distance from the base centre).
With the foot placed symmetrically about the hip's mid-stance point (Raibert) the foot stays within
``|v_hip| T_st / 2`` of the hip, so a command is feasible iff::

    |v_hip| T_st <= 2 margin sqrt(L^2 - h^2)

with ``L`` the leg's reach (thigh + shank: the hip-pitch joint to the knee plus the knee to the foot,
at full extension) and ``h`` the hip-pitch joint's height above the foot centre when standing. (The
Raibert planner's check, :func:`wbc.gaits.command.check_feasible` as called by wbc.run, takes the
standing hip-to-foot distance as the reach: a bent leg's, so it refuses go2 above 0.554 m/s.)
"""

from __future__ import annotations

import math

import numpy as np

from ..gaits.command import InfeasibleCommandError, check_feasible
from ..gaits.scheduler import GaitSchedule
from ..model.robot import RobotModel

#: the part of the reach the planner may use (the rest is room for the swing and the feedback)
MARGIN = 0.8


def leg_reach(robot: RobotModel, foot: str) -> tuple[float, float]:
    """``(L, h)`` of ``foot``'s leg at the standing configuration: the reach thigh + shank [m] (the
    two joints above the foot: knee and hip pitch) and the hip-pitch joint's height above the foot."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, robot.standing_configuration())
    fid = robot.frame_id(foot)
    knee = m.frames[fid].parentJoint
    hip = m.parents[knee]
    pf, pk, ph = d.oMf[fid].translation, d.oMi[knee].translation, d.oMi[hip].translation
    return float(np.linalg.norm(pk - ph) + np.linalg.norm(pf - pk)), float(ph[2] - pf[2])


def max_step(robot: RobotModel) -> float:
    """The largest foot distance from the hip's mid-stance point the planner uses: ``margin
    sqrt(L^2 - h^2)`` of the shortest leg (module docstring) [m]."""
    out = math.inf
    for f in robot.profile.feet:
        L, h = leg_reach(robot, f)
        out = min(out, MARGIN * math.sqrt(max(L * L - h * h, 0.0)))
    return out


def check_command(vx: float, vy: float, wz: float, gait: GaitSchedule, robot: RobotModel,
                  hip_offset: float) -> float:
    """Raise :class:`InfeasibleCommandError` (one line: the limit and the flags that change it) if
    ``gait`` cannot follow ``(vx, vy, wz)`` on ``robot``; return the stride utilisation (<= 1)."""
    try:
        return check_feasible(vx, vy, wz, gait, max_step=max_step(robot), hip_offset=hip_offset)
    except InfeasibleCommandError as exc:
        raise InfeasibleCommandError(f"{exc} (planner mpc; flags: --period, --duty, --gait, --command)") from None
