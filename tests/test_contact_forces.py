"""Contact forces are keyed as the plant and the profile name the contacts ('FL_FOOT'); the old
'contact:FL_FOOT' keys stay as aliases; a missing key names the keys that exist.

On main ``out.forces`` was keyed 'contact:FL_FOOT' only and a wrong key gave a bare KeyError.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.contact_forces import UnknownContactError
from wbc.controller import WholeBodyController
from wbc.errors import InputError
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.plants import MujocoPlant
from wbc.stack import Stack
from wbc.tasks import ComTask, PostureTask
from wbc.tasks.contact import PointContact


@pytest.fixture(scope="module")
def standing():
    r = wbc.load_robot("solo12")
    q, v = r.standing_configuration(), np.zeros(r.nv)
    r.update(q, v)
    com = ComTask(r, kp=50.0)
    com.set_target_from_robot(r)
    contacts = [PointContact(f, r, mu=0.8) for f in r.profile.feet]
    ctl = WholeBodyController(r, InverseDynamics(r, Stack([[com], [PostureTask(r, kp=10.0)]]), contacts))
    return r, q, v, ctl.compute(0.0, q, v, updated=True)


def test_forces_are_keyed_by_the_profile_and_plant_names(standing):
    r, q, v, out = standing
    assert out.status == "solved"
    feet = list(r.profile.feet)
    assert list(out.forces) == feet  # 'FL_FOOT', ..., as the profile says
    plant = MujocoPlant(r)
    plant.reset(q)
    assert set(plant.contact_forces()) == set(out.forces)  # the plant's keys
    # the forces hold the robot: their vertical sum is m g (Pinocchio's mass, a hand check)
    fz = sum(out.forces[f][2] for f in feet)
    assert abs(fz - r.mass * 9.81) < 5e-8  # (at rest, CoM held: measured 5.2e-9 N)
    for f in feet:  # the old keys are aliases of the same arrays
        assert out.forces[f"contact:{f}"] is out.forces[f] and f"contact:{f}" in out.forces
    assert out.solution.forces.keys() == out.forces.keys()


def test_a_missing_key_names_the_keys_that_exist(standing):
    _, _, _, out = standing
    with pytest.raises(UnknownContactError, match=r"no contact force 'FL_foot': the contacts are \['FL_FOOT'") as ei:
        out.forces["FL_foot"]
    assert isinstance(ei.value, KeyError) and isinstance(ei.value, InputError)
    assert out.forces.get("FL_foot") is None and "FL_foot" not in out.forces
