"""The MPC-planned gaits' whole-body side (wbc/quadruped_control.py, wbc/mpc/planner.py): the MPC plans inside
the whole-body QP's contact force ramp, the QP realises the MPC's contact forces (MuJoCo's measured
forces against the MPC's), and the bound and the pace in closed loop."""

import math

import numpy as np
import pytest

from wbc.errors import InputError, WbcError
from wbc.quadruped_control import LocomotionController
from wbc.mpc import srb
from wbc.mpc.convex_mpc import ConvexMPC, MPCProblem, MPCWeights

N, DT = 10, 0.025


def _smooth(x: float) -> float:
    """6x^5 - 15x^4 + 10x^3 clamped to [0, 1], written out here."""
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10.0 + x * (6.0 * x - 15.0))


@pytest.mark.parametrize("blind", [False, True])
def test_force_scale_is_the_contact_ramp(go2, blind):
    """The MPC's normal-force bound of foot i in step k is the whole-body QP's ramp at the step's
    midpoint t_m, derived here from the gait table: phase ph = ((t_m - t0) / T - o_i) mod 1, in stance
    for ph < d, seconds since touchdown ph T and to lift-off (d - ph) T, factor S(since / r) S(left / r).
    Also walking blind (a BlindTerrain replaces the controller's scheduler): there the MPC kept the
    replaced scheduler, never updated, and bounded every step-0 force to 0 (terrain_step with
    ``--planner mpc`` fell at 0.18 s)."""
    from wbc.gaits.touchdown import BlindTerrain

    ctl = LocomotionController(go2, gait="bound", planner="mpc", terrain=BlindTerrain() if blind else None)
    mpc, sc = ctl.mpc, ctl.scheduler.schedule
    T, d, r = sc.period, sc.duty, ctl.ramp
    seen = []
    for t in (0.0, 0.013, 0.1, 0.21, 0.305):
        st = ctl.scheduler.update(t)
        contact = mpc.contact_schedule(t, st.stance)
        s = mpc.force_scale(t, contact)
        assert s.shape == (mpc.config.horizon, 4)
        for k in range(mpc.config.horizon):
            tm = t + (k + 0.5) * mpc.config.dt
            for i in range(4):
                ph = (tm / T - sc.offsets[i]) % 1.0
                want = _smooth(ph * T / r) * _smooth((d - ph) * T / r) if (contact[k, i] and ph < d) else 0.0
                assert s[k, i] == pytest.approx(want, abs=1e-12), (t, k, i)
        seen.extend(s[contact].tolist())
    seen = np.array(seen)
    assert np.any((seen > 0.05) & (seen < 0.95)) and np.any(seen == 1.0)  # ramps and full stances both seen


@pytest.mark.parametrize("gait,period,duty", [("trot", 0.475, 0.6), ("bound", None, None), ("pace", None, None)])
def test_force_scale_stays_in_the_unit_interval(go2, gait, period, duty):
    """Every tick of two periods: the ramp's quintic rounds to 1 + 2e-15 near its end (seen: a go2 trot
    of period 0.475 s stopped at 0.04 s on ConvexMPC's [0, 1] check of f_scale)."""
    ctl = LocomotionController(go2, gait=gait, period=period, duty=duty, planner="mpc")
    mpc = ctl.mpc
    for t in np.arange(0.0, 2.0 * ctl.scheduler.schedule.period, 1e-3):
        st = ctl.scheduler.update(float(t))
        s = mpc.force_scale(float(t), mpc.contact_schedule(float(t), st.stance))
        assert np.all((s >= 0.0) & (s <= 1.0)), (t, s.max())


def _trot_problem(robot, f_scale=None):
    """Diagonal FL+HR for 5 steps, then FR+HL, from rest to 1 m/s (as tests/test_mpc.py's problem)."""
    x0 = srb.state_from_robot(robot)
    feet = np.array([robot.frame_position(f) for f in robot.profile.feet])
    contact = np.zeros((N, 4), bool)
    contact[:5, [0, 3]] = True
    contact[5:, [1, 2]] = True
    xr = np.tile(x0, (N, 1))
    k = np.arange(1, N + 1) * DT
    xr[:, 3] += k
    xr[:, 9] = 1.0
    com = 0.5 * (np.vstack([x0[3:6], xr[:-1, 3:6]]) + xr[:, 3:6])
    return MPCProblem(x0, xr, contact, feet[None] - com[:, None], 0.0, DT, f_scale)


def test_mpc_forces_stay_under_the_scaled_bound(go2):
    """With f_scale the normal forces stay under f_scale f_max (a foot scaled to 0 carries nothing);
    without it the same problem's HR force on step 0 is 220 N (measured), beyond 0.2 f_max = 78.9 N,
    so the check is not vacuous; with it HR is held at the cap (measured 78.9 N) and FL carries
    nothing on step 1 (30 N without the scale)."""
    body = srb.RigidBody.from_robot(go2)
    free = ConvexMPC(body, N, DT, MPCWeights()).solve(_trot_problem(go2))
    scale = np.ones((N, 4))
    scale[0] = 0.2
    scale[1, 0] = 0.0
    capped = ConvexMPC(body, N, DT, MPCWeights()).solve(_trot_problem(go2, scale))
    fmax = 2.5 * body.mass * srb.G
    assert free.ok and capped.ok
    assert free.forces[0, 3, 2] > 0.2 * fmax + 50.0 and free.forces[1, 0, 2] > 10.0
    assert np.all(capped.forces[..., 2] <= scale * fmax + 1e-6)
    assert np.abs(capped.forces[1, 0]).max() <= 1e-6 * fmax
    assert capped.forces[0, 3, 2] > 0.19 * fmax  # it uses what it may


def test_bad_force_scale_is_named(go2):
    mpc = ConvexMPC(srb.RigidBody.from_robot(go2), N, DT, MPCWeights())
    with pytest.raises(InputError, match=r"f_scale: expected shape \(10, 4\)"):
        mpc.solve(_trot_problem(go2, np.ones((N, 3))))
    bad = np.ones((N, 4))
    bad[2, 1] = math.nan
    with pytest.raises(InputError, match=r"f_scale must lie in \[0, 1\]"):
        mpc.solve(_trot_problem(go2, bad))
    bad[2, 1] = 1.5
    with pytest.raises(InputError, match=r"f_scale must lie in \[0, 1\]"):
        mpc.solve(_trot_problem(go2, bad))


def test_bad_mpc_force_weight_is_named(go2):
    from wbc.quadruped_control import LocomotionGains

    with pytest.raises(WbcError, match="reg_weight|weight"):
        LocomotionController(go2, planner="mpc", gains=LocomotionGains(mpc_force_weight=-1.0))


# ---------------------------------------------------------------------------- closed loop
def _sim(robot, gait, cmd, duration, **kw):
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    return simulate(load_scenario("trot"), robot_name=robot, duration=duration, command=cmd, progress=False,
                    write_files=False, gait={"planner": "mpc", "name": gait}, **kw)


@pytest.mark.slow
def test_realised_forces_follow_the_mpc():
    """MuJoCo's measured normal forces follow the MPC's step forces (the QP's force references) on a
    go2 trot at 1.0 m/s, 1.5 s: rms over the ticks where the MPC loads a foot (f_z > 1 N), measured
    7.5 N (13.9 N before the MPC's levers were fixed; 22.6 N with the force tracking's weight 0 and
    21.0 N on the main of that time: there the QP's force
    regularisation toward the MPC's forces sat on the last level with weight 1e-4)."""
    s = _sim("go2", "trot", (1.0, 0.0, 0.0), 1.5, record=True)
    log = s["log"]
    ref, real = log["f_ref"][..., 2], log["forces"][..., 2]
    on = ref > 1.0
    rms = float(np.sqrt(np.mean((real - ref)[on] ** 2)))
    assert not s["fell"] and s["solver_failures"] == 0
    assert on.mean() > 0.3   # about half the foot-ticks are loaded by the MPC
    assert rms < 18.0, rms


@pytest.mark.slow
@pytest.mark.parametrize("robot,gait,cmd", [
    ("go2", "bound", (1.0, 0.0, 0.0)),   # measured vx 1.008
    ("a1", "pace", (0.8, 0.0, 0.0)),     # measured vx 0.750
    ("go2", "gallop", (2.0, 0.0, 0.0)),  # measured vx 1.951 (1.0 m/s: 1.008; main fell at 0.48 s at 1.0)
])
def test_mpc_gaits_10s(robot, gait, cmd):
    """10 s of each dynamic gait (on 7128f3c the bound fell at 0.36 s, the pace at 0.66 s rolling,
    the gallop at 1.0 m/s at 0.48 s)."""
    s = _sim(robot, gait, cmd, 10.0)
    assert not s["fell"] and s["solver_failures"] == 0 and s["gait"] == gait
    assert s["mpc"]["failures"] == 0
    assert abs(s["mean_speed"]["vx"] - cmd[0]) <= 0.1 * cmd[0], s["mean_speed"]


@pytest.mark.slow
def test_go2_trot_survives_lateral_pushes():
    """go2 trots at 1.0 m/s under the MPC through four lateral pushes of 1.0 m/s (tasks/
    trot_push_lateral.toml: +y at 2, 6 s, -y at 4, 8 s; issue 22's push target). Measured: no fall,
    vx 1.011, 0 failures (main, with the scenario file: no fall, vx 1.009)."""
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    s = simulate(load_scenario("trot_push_lateral"), progress=False, write_files=False, gait={"planner": "mpc"})
    assert len(s["pushes"]) == 4 and not s["fell"] and s["solver_failures"] == 0
    assert abs(s["mean_speed"]["vx"] - 1.0) <= 0.1


def _touchdowns(robot, log, t_min=1.0, quiet=20, window=30, f_on=2.0):
    """Every touchdown in MuJoCo's measured forces (a foot's f_z rising through ``f_on`` N after
    ``quiet`` ticks below it, after ``t_min`` s): the peak f_z over the ``window`` ticks from the one
    before, and the foot's world velocity at that tick (Pinocchio, from the logged q and v)."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    T, F, Q, V = (np.asarray(log[k]) for k in ("t", "forces", "q", "v"))
    fids = [m.getFrameId(f) for f in robot.profile.feet]
    out = []
    for i, fid in enumerate(fids):
        fz, below = F[:, i, 2], 0
        for k in range(1, len(T) - window):
            if fz[k - 1] < f_on:
                below += 1
                continue
            if below >= quiet and T[k] > t_min:
                pin.forwardKinematics(m, d, Q[k - 1], V[k - 1])
                pin.updateFramePlacements(m, d)
                v = pin.getFrameVelocity(m, d, fid, pin.LOCAL_WORLD_ALIGNED).linear
                out.append((fz[k - 1:k + window].max(), v[2], math.hypot(v[0], v[1])))
            below = 0
    return np.array(out)


@pytest.mark.slow
def test_touchdowns_are_soft(go2):
    """go2 lateral trot 0.5 m/s under the MPC, 3 s: the feet meet the ground without sliding in and
    the landing foot's force does not spike. With the MPC the swing's touchdown point is frozen for
    the last fifth of the swing (the last re-plan, 10-30 ms before touchdown, had the foot arrive
    moving). Measured over 16 touchdowns, medians: |v_xy| at contact 0.30 m/s (0.67 before, with the
    re-plan), peak f_z in the first 30 ms 74 N (90 N before; main 269 N; m g / 2 = 79 N)."""
    s = _sim("go2", "trot", (0.0, 0.5, 0.0), 3.0, record=True)
    assert not s["fell"] and s["solver_failures"] == 0
    td = _touchdowns(go2, s["log"])
    assert len(td) >= 12  # 4 feet x 2 s / 0.53 s period (measured 16)
    peak, _, vxy = np.median(td, axis=0)
    assert vxy < 0.45, vxy
    assert peak < 85.0, peak
