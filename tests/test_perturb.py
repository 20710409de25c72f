"""Perturbations (wbc.perturb) and their effect in the plant, and the run's seed.

* every field of :class:`Perturbations` is validated where it is built (ConfigError naming it);
* the seeded push generators draw what their docstrings say (times in the jitter window, the
  stated size, a uniform azimuth) and one generator state gives one sequence;
* the plant's payload and mass scale give the mass matrix of a Pinocchio model with the same
  point mass appended (an independent composition of the inertias); the terrain step's ground,
  found by MuJoCo's ray cast, has the stated height and edges (placed from Pinocchio's foot
  positions), and it holds the feet at the stated heights;
* one seed gives a bit-identical summary.json (the wall-clock keys aside), another seed another.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import ConfigError
from wbc.model.loader import load_robot
from wbc.perturb import (PATCH_HEIGHT, TERRAIN_GAP, TERRAIN_LENGTH, Perturbations, Push, random_pushes,
                         scenario_pushes, terrain_step_ahead)
from wbc.plants.mujoco_plant import MujocoPlant
from wbc.run import TIMING_KEYS, _build_plant, simulate
from wbc.scenario import load_scenario
from wbc.sweep.spec import load_spec
from wbc.sweep.spec import perturbations as sweep_perturbations
from wbc.terrain import Step, Terrain


@pytest.mark.parametrize("kwargs, field", [
    ({"payload_mass": -1.0}, "payload_mass"),
    ({"payload_mass": float("nan")}, "payload_mass"),
    ({"payload_offset": (0.0, 0.0)}, "payload_offset"),
    ({"payload_offset": (0.0, "a", 0.0)}, "payload_offset[1]"),
    ({"link_mass_scale": 0.0}, "link_mass_scale"),
    ({"ground_friction": -0.1}, "ground_friction"),
    ({"ground_friction": float("inf")}, "ground_friction"),
    ({"motor_strength": 0.0}, "motor_strength"),
    ({"latency_ticks": 1.5}, "latency_ticks"),
    ({"latency_ticks": -1}, "latency_ticks"),
    ({"latency_ticks": True}, "latency_ticks"),
    ({"encoder_noise": -1e-3}, "encoder_noise"),
    ({"imu_noise": float("nan")}, "imu_noise"),
    ({"friction_patch": ("FL_FOOT",)}, "friction_patch"),
    ({"friction_patch": ("FL_FOOT", 0.0)}, "friction_patch mu"),
    ({"friction_patch": (3, 0.2)}, "friction_patch"),
    ({"terrain_step": 2.0}, "terrain_step"),
    ({"pushes": ((1.0, (0, 0, 0)),)}, "pushes"),
])
def test_bad_perturbations_are_refused_by_name(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Perturbations(**kwargs)


def test_push_validation_and_order():
    with pytest.raises(ConfigError, match="Push.time"):
        Push(-1.0, (0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="Push.velocity"):
        Push(1.0, (0.0, 0.0))
    p = Perturbations(pushes=[Push(2.0, (1, 0, 0)), Push(1.0, (0, 1, 0))])
    assert [x.time for x in p.pushes] == [1.0, 2.0] and isinstance(p.pushes, tuple)


def test_random_pushes_draw_what_they_say():
    rng = np.random.default_rng(3)
    P = random_pushes(rng, speed=0.3, start=1.0, every=2.0, until=61.0)
    assert len(P) == 30
    for k, p in enumerate(P):
        assert abs(p.time - (1.0 + 2.0 * k)) <= 0.5
        assert math.isclose(math.hypot(*p.velocity[:2]), 0.3, rel_tol=1e-12) and p.velocity[2] == 0
    az = np.array([math.atan2(p.velocity[1], p.velocity[0]) for p in P])
    # 30 uniform azimuths: every quadrant is hit (probability of a miss < 4 * 0.75^30 = 7e-4)
    assert len({int((a + math.pi) // (math.pi / 2)) for a in az}) == 4
    again = random_pushes(np.random.default_rng(3), speed=0.3, start=1.0, every=2.0, until=61.0)
    assert again == P
    assert random_pushes(np.random.default_rng(4), speed=0.3, start=1.0, every=2.0, until=61.0) != P


def test_scenario_pushes_nominal_and_random():
    nominal = scenario_pushes({"start": 2.0, "every": 2.0, "velocity": [0.0, 0.3, 0.0]}, 9.0,
                              np.random.default_rng(0))
    assert [p.time for p in nominal] == [2.0, 4.0, 6.0, 8.0]
    assert all(p.velocity == (0.0, 0.3, 0.0) for p in nominal)
    rand = scenario_pushes({"start": 2.0, "every": 2.0, "velocity": [0.0, 0.3, 0.1], "random": True}, 9.0,
                           np.random.default_rng(0))
    assert len(rand) == 4
    for k, p in enumerate(rand):
        assert abs(p.time - 2.0 * (k + 1)) <= 0.5
        assert 0.75 * 0.3 <= math.hypot(*p.velocity[:2]) <= 1.25 * 0.3 and p.velocity[2] == 0.1
    with pytest.raises(ConfigError, match="random"):
        scenario_pushes({"velocity": [0, 0, 0], "random": "yes"}, 5.0, np.random.default_rng(0))


def _mj_mass_matrix_in_pin_coords(plant, q):
    plant.reset(q)
    M = plant.mass_matrix()
    T = plant.velocity_transform(q)  # v_pin = T qvel -> M_pin = T^-T M_mj T^-1
    Ti = np.linalg.inv(T)
    return Ti.T @ M @ Ti


def test_payload_and_mass_scale_match_pinocchio():
    robot = load_robot("solo12")
    q = robot.standing_configuration()
    q[7:] += 0.1 * np.sin(np.arange(robot.nq - 7))
    mass, off, scale = 1.3, np.array([0.07, -0.02, 0.03]), 1.2
    plant = MujocoPlant(robot)
    plant.scale_masses(scale)
    plant.add_payload(mass, off)
    # the independent model: every inertia scaled, then a point mass appended to the base joint
    pm = robot.model.copy()
    for j in range(1, pm.njoints):
        Y = pm.inertias[j]
        pm.inertias[j] = pin.Inertia(scale * Y.mass, Y.lever, scale * Y.inertia)
    pm.appendBodyToJoint(1, pin.Inertia(mass, off, np.zeros((3, 3))), pin.SE3.Identity())
    ref = pin.crba(pm, pm.createData(), q)
    ref = np.triu(ref) + np.triu(ref, 1).T
    got = _mj_mass_matrix_in_pin_coords(plant, q)
    arm = np.diag(np.r_[np.zeros(6), robot.model.armature[6:]])
    np.testing.assert_allclose(got, ref + arm, rtol=1e-9, atol=1e-10)
    assert math.isclose(mujoco.mj_getTotalmass(plant.model),
                        scale * sum(Y.mass for Y in robot.model.inertias) + mass, rel_tol=1e-12)


def _sweep_terrain_steps(tmp_path) -> dict[float, Perturbations]:
    """The Perturbations of a sweep's runs over ``terrain_step = [0.03, -0.03]`` (wbc.sweep.spec)."""
    p = tmp_path / "s.toml"
    p.write_text('scenario = "trot"\nduration = 1.0\n[axes.terrain_step]\nvalues = [0.03, -0.03]\n')
    return {r.params["terrain_step"]: sweep_perturbations(r.params) for r in load_spec(p).runs}


@pytest.mark.parametrize("via", ["perturbation", "sweep"])
@pytest.mark.parametrize("h", [0.03, -0.03], ids=["step", "hole"])
def test_terrain_step_against_mj_ray(h, via, tmp_path):
    """MuJoCo's ray cast straight down onto the plant's static geoms, on each foot's line (y), finds
    the ground at ``h`` on ``[x0, x0 + TERRAIN_LENGTH)`` and at 0 before and after it, with ``x0``
    the front feet's x (Pinocchio, at the start configuration) + TERRAIN_GAP: 2 mm either side of
    each edge and in the middle; the same for a sweep's ``terrain_step`` parameter."""
    perturb = Perturbations(terrain_step=h) if via == "perturbation" else _sweep_terrain_steps(tmp_path)[h]
    robot = load_robot("solo12")
    q0 = robot.standing_configuration()
    robot.update(q0, np.zeros(robot.nv))
    feet = {f: robot.frame_position(f)[:2].copy() for f in robot.profile.feet}
    x0 = max(p[0] for p in feet.values()) + TERRAIN_GAP
    x1 = x0 + TERRAIN_LENGTH
    plant, _ = _build_plant(robot, perturb, q0, 1e-3)
    m, d = plant.model, plant.data
    gid = np.zeros(1, dtype=np.int32)
    for y in sorted({round(float(p[1]), 6) for p in feet.values()}):
        for x, z in ((x0 - 2e-3, 0.0), (x0 + 2e-3, h), (0.5 * (x0 + x1), h), (x1 - 2e-3, h), (x1 + 2e-3, 0.0)):
            dist = mujoco.mj_ray(m, d, np.array([x, y, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
            assert m.geom_bodyid[gid[0]] == 0, (x, y, m.geom(int(gid[0])).name)  # the ground, not the robot
            # measured 1.1e-16 (boxes and the plane)
            assert 1.0 - dist == pytest.approx(z, abs=1e-12), (h, x, y)


def test_terrain_step_refuses_a_second_terrain_and_no_feet():
    robot = load_robot("solo12")
    with pytest.raises(ConfigError, match=r"has \[\[terrain\]\]: leave the perturbation terrain_step at 0"):
        _build_plant(robot, Perturbations(terrain_step=0.03), robot.standing_configuration(), 1e-3,
                     terrain=Terrain((Step(0.05, 2.0),)))
    with pytest.raises(ConfigError, match="terrain_step: the robot has no feet"):
        terrain_step_ahead({}, 0.03)
    with pytest.raises(ConfigError, match=r"terrain_step must be within \+-0.5 m, got 0.7"):
        terrain_step_ahead({"FL_FOOT": np.zeros(2)}, 0.7)


def test_terrain_holds_the_feet_at_the_stated_heights():
    robot = load_robot("solo12")
    q0 = robot.standing_configuration()
    robot.update(q0, np.zeros(robot.nv))
    xs = [robot.frame_position(f)[0] for f in robot.profile.feet]
    x0 = max(xs) + TERRAIN_GAP  # the region starts here
    # shift the robot so every foot is over the region: dx in [x0 - min(xs), x0 + L - max(xs)]
    dx = 0.5 * ((x0 - min(xs)) + (x0 + TERRAIN_LENGTH - max(xs)))
    for h in (0.03, -0.03):
        plant, _ = _build_plant(robot, Perturbations(terrain_step=h), q0, 1e-3)
        for x, z, touching in ((dx, h + 0.002, False), (dx, h - 0.001, True),
                               (0.0, 0.002, False), (0.0, -0.001, True)):
            q = q0.copy()
            q[0] += x
            q[2] += z
            plant.reset(q)
            assert all(c == touching for c in plant.foot_in_contact().values()), (h, x, z)


def test_friction_patch_under_one_foot():
    robot = load_robot("solo12")
    plant, q0 = _build_plant(robot, Perturbations(friction_patch=("FL_FOOT", 0.2)), robot.standing_configuration(),
                             1e-3)
    assert math.isclose(q0[2] - robot.standing_configuration()[2], PATCH_HEIGHT)
    plant.reset(q0)
    assert plant.foot_in_contact() == {"FL_FOOT": True, "FR_FOOT": False, "HL_FOOT": False, "HR_FOOT": False}
    # the contact takes the patch's friction (priority 1), not the foot's or the floor's
    g = plant.model.geom("friction_patch").id
    c = next(plant.data.contact[i] for i in range(plant.data.ncon) if g in (plant.data.contact[i].geom1,
                                                                           plant.data.contact[i].geom2))
    assert math.isclose(c.friction[0], 0.2)


@pytest.mark.slow
def test_unknown_gain_and_foot_are_refused():
    sc = load_scenario("trot")
    with pytest.raises(ConfigError, match="did you mean 'swing_kp'"):
        simulate(sc, duration=0.01, progress=False, write_files=False, gains={"swing_kpp": 1.0})
    with pytest.raises(ConfigError, match="no foot 'LF'"):
        simulate(sc, duration=0.01, progress=False, write_files=False,
                 perturb=Perturbations(friction_patch=("LF", 0.2)))
    with pytest.raises(ConfigError, match="seed"):
        simulate(sc, duration=0.01, progress=False, write_files=False, seed=-1)
    with pytest.raises(ConfigError, match="600 s"):
        simulate(sc, duration=1e9, progress=False, write_files=False)


def test_record_log_shapes():
    sc = load_scenario("trot")
    s = simulate(sc, duration=0.05, progress=False, write_files=False, record=True)
    L = s["log"]
    n = 50
    assert L["t"].shape == (n,) and L["q"].shape == (n, 19) and L["v"].shape == (n, 18)
    assert L["tau"].shape == (n, 12) and L["command"].shape == (n, 3) and L["contact"].shape == (n, 4)
    assert L["contact"].dtype == bool and L["status"].shape == (n,) and set(L["status"]) <= {
        "solved", "degraded", "infeasible", "failed"}
    np.testing.assert_array_equal(L["t"], np.arange(n) * 1e-3)


def _summary_file(tmp_path, name, seed):
    out = tmp_path / name
    simulate(load_scenario("trot_push"), duration=2.6, out_dir=out, seed=seed, progress=False,
             perturb=Perturbations(encoder_noise=1e-3, imu_noise=5e-3))
    d = json.loads((out / "summary.json").read_text())
    return {k: v for k, v in d.items() if k not in TIMING_KEYS}


@pytest.mark.slow
def test_same_seed_same_summary_other_seed_other(tmp_path):
    """trot_push pushes about every 2 s from t = 2 +- 0.5 s, so a 2.6 s run has its first push."""
    a = _summary_file(tmp_path, "a", 7)
    b = _summary_file(tmp_path, "b", 7)
    c = _summary_file(tmp_path, "c", 8)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert len(a["pushes"]) == 1 and len(c["pushes"]) == 1
    assert a["pushes"] != c["pushes"]
    assert a["mean_speed"] != c["mean_speed"] and a["base_height"] != c["base_height"]


@pytest.mark.parametrize("push, needle", [
    ("start = 1.0", "needs velocity"),
    ("velocity = [0.3, 0.0]", "push velocity"),
    ("velocity = [0.3, 0.0, 0.0]\nrandom = 1", "random must be true or false"),
    ("velocity = [0.3, 0.0, 0.0]\nevery = -2.0", "push every"),
])
def test_bad_scenario_push_is_refused_when_loaded(tmp_path, push, needle):
    f = tmp_path / "bad_push.toml"
    f.write_text(f'name = "bad_push"\n[gait]\nname = "trot"\n[[push]]\n{push}\n')
    with pytest.raises(ConfigError, match=f"bad_push.toml: .*{needle}"):
        load_scenario(str(f))
