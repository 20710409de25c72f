"""Profiles a pip user writes: ``load_robot("path/to/robot.toml")``, ``robots/NAME.toml`` under the
working directory by name, and the no-profile error's advice followed literally.

On main the advice ("write robots/my_robot.toml ... load_robot('my_robot')") failed: ``robots/`` in
the working directory was not searched, and ``load_robot('my_robot.toml')`` was rejected as an
unknown model file type.
"""

from __future__ import annotations

import re
import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError
from wbc.quadruped_control import LocomotionController
from wbc.model.loader import require_feet


def _hyq_profile(advice: str, hyq) -> str:
    """The profile the advice asks for, filled in for hyq: every key the advice names, with the
    [source] clause copied from it verbatim."""
    source = re.search(r"\[source\] (example_robot_data = \"[^\"]+\")", advice).group(1)
    feet = ["lf_foot", "rf_foot", "lh_foot", "rh_foot"]
    joints = ", ".join(f"{x:.6f}" for x in hyq.q0[7:])
    return (f'name = "my_robot"\nfloating_base = true\nbase_frame = "base_link"\n\n'
            f"[source]\n{source}\n\n[feet]\nframes = {feet!r}\nradius = 0.02\n\n"
            f"[posture]\njoints = [{joints}]\n").replace("'", '"')


def test_the_no_profile_advice_works_when_followed_literally(tmp_path, monkeypatch):
    hyq = wbc.load_robot("hyq")  # an example-robot-data quadruped without a shipped profile
    with pytest.raises(ConfigError, match="Write a profile") as ei:
        LocomotionController(hyq)
    advice = str(ei.value)
    # the advice: write robots/my_robot.toml ... load it by name: load_robot("my_robot"), or by path
    path = re.search(r"e\.g\. (robots/\w+\.toml)", advice).group(1)
    by_name = re.search(r"load_robot\(\"(\w+)\"\)", advice).group(1)
    by_path = re.search(r"load_robot\(\"([\w/]+\.toml)\"\)", advice).group(1)
    assert (path, by_name, by_path) == ("robots/my_robot.toml", "my_robot", "path/to/my_robot.toml")
    assert re.search(r"see wbc\.load_profile\(\"solo12\"\)\.path", advice)
    assert wbc.load_profile("solo12").path.is_file()  # the example it points to exists for a pip user

    monkeypatch.chdir(tmp_path)
    (tmp_path / "robots").mkdir()
    (tmp_path / path).write_text(_hyq_profile(advice, hyq))
    r = wbc.load_robot(by_name)
    prof = require_feet(r, 4, "LocomotionController")  # the check that refused hyq
    assert prof.path.resolve() == (tmp_path / path).resolve()
    assert r.nq == hyq.nq and np.allclose(r.q0, hyq.q0, atol=1e-6)
    # by path, as the advice also says (relative and absolute)
    (tmp_path / "path" / "to").mkdir(parents=True)
    (tmp_path / by_path).write_text(_hyq_profile(advice, hyq))
    for p in (by_path, str(tmp_path / by_path)):
        assert wbc.load_robot(p).profile.feet == ("lf_foot", "rf_foot", "lh_foot", "rh_foot")


@pytest.mark.slow
def test_a_profile_file_is_loaded_by_path(tmp_path, monkeypatch):
    ur5 = wbc.load_profile("ur5")
    text = ur5.path.read_text()
    (tmp_path / "arm.toml").write_text(text.replace('name = "ur5"', 'name = "my_arm"'))
    r = wbc.load_robot(tmp_path / "arm.toml")
    assert r.name == "my_arm" and r.profile.end_effector == ur5.end_effector
    ref = wbc.load_robot("ur5")
    assert r.nq == ref.nq and np.array_equal(r.q0, ref.q0)
    with pytest.raises(ConfigError, match="does not exist"):
        wbc.load_robot(tmp_path / "missing.toml")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"\./robots/"):  # the error says where names are looked up
        wbc.load_profile("no_such_robot")


@pytest.mark.slow
def test_the_cli_runs_a_scenario_on_a_profile_written_by_the_advice(tmp_path, monkeypatch, capsys):
    """The same advice, then ``wbc run trot --robot my_robot`` from that folder (13 s)."""
    from wbc.cli import main

    hyq = wbc.load_robot("hyq")
    with pytest.raises(ConfigError) as ei:
        LocomotionController(hyq)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "my_robot.toml").write_text(_hyq_profile(str(ei.value), hyq))
    assert "my_robot" in wbc.list_profiles()
    rc = main(["run", "trot", "--robot", "my_robot", "--duration", "0.05", "--out", str(tmp_path / "out"), "-q"])
    out = capsys.readouterr()
    assert rc == 0 and "ok: 0.05 s" in out.out, (rc, out.out, out.err)
