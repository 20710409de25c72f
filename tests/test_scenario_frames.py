"""Stack files name frames by their role in the robot's profile ("@end_effector", "@base_frame",
"@feet[i]"), so one file serves every robot whose profile gives the role, and refuses the others
with a ConfigError naming the role.

On main ``wbc run reach --robot panda`` failed with "robot 'panda' has no frame 'tool0'" (the
stack hard-coded the ur5's frame).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.cli import main
from wbc.config import read_stack_file, run_ik_stack
from wbc.errors import ConfigError
from wbc._toml import read_toml
from wbc.scenario import list_ik_stacks, profile_frame, scenario_path


def _frame_tasks(cfg):
    return [t for lv in cfg.stack.levels for t in lv.tasks if hasattr(t, "frame")]


@pytest.mark.slow
def test_reach_runs_on_the_panda_with_the_panda_end_effector():
    s = run_ik_stack("reach", robot="panda")
    assert s["converged"], s["max_error"]
    r = wbc.load_robot("panda")
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, np.asarray(s["q"]))
    p = data.oMf[r.model.getFrameId("panda_hand_tcp")].translation
    target = read_toml(scenario_path("reach"))["level"][0]["task"][0]["target"]["position"]
    assert np.abs(p - target).max() < 4e-6  # measured 3.9e-7 m (Pinocchio's FK at the final q)


@pytest.mark.slow
def test_every_shipped_ik_stack_builds_on_its_own_robot_with_the_profile_frames():
    for name in list_ik_stacks():
        d = read_toml(scenario_path(name))
        cfg = read_stack_file(name)
        prof = cfg.robot.profile
        roles = {"@end_effector": prof.end_effector, "@base_frame": prof.base_frame,
                 **{f"@feet[{i}]": f for i, f in enumerate(prof.feet)}}
        written = [t.get("frame") for lv in d.get("level", []) for t in lv.get("task", []) if "frame" in t]
        built = [t.frame for t in _frame_tasks(cfg)]
        assert built == [roles.get(w, w) for w in written], (name, built, written)


def test_a_stack_on_another_quadruped_takes_its_feet_and_base():
    cfg = read_stack_file("solo12_base_ik", robot="go2")
    prof = cfg.robot.profile
    assert [t.frame for t in _frame_tasks(cfg)] == [*prof.feet, prof.base_frame]


@pytest.mark.slow
def test_a_robot_whose_profile_lacks_the_role_is_refused_by_name(capsys):
    with pytest.raises(ConfigError, match=r"frame '@end_effector': robot 'solo12' has no end_effector"):
        read_stack_file("reach", robot="solo12")
    r = wbc.load_robot("ur5")
    with pytest.raises(ConfigError, match=r"has 0 feet"):
        profile_frame(r, "@feet[0]", "here")
    with pytest.raises(ConfigError, match="unknown profile role 'hand'"):
        profile_frame(r, "@hand", "here")
    assert main(["run", "reach", "--robot", "solo12", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wbc: error: ") and "no end_effector" in err[0], err
