"""The API reference (mkdocs + mkdocstrings, mkdocs.yml at the root, pages in docs/api/) builds
from the docstrings with --strict (a page naming a module or member that no longer exists, or a
docstring whose Args name no parameter, fails the build), and its pages hold the public API."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings_handlers") is None,
    reason="mkdocs / mkdocstrings[python] not installed (pip install '.[test]' or '.[docs]' installs them)")


def test_every_api_page_names_an_importable_module():
    pages = sorted((ROOT / "docs" / "api").glob("*.md"))
    nav = (ROOT / "mkdocs.yml").read_text()
    assert pages and all(p.name in nav for p in pages), [p.name for p in pages]
    for p in pages:
        for ident in re.findall(r"^::: ([\w.]+)", p.read_text(), re.M):
            mod = ident if not _missing(ident) else ident.rsplit(".", 1)[0]  # a member: its module
            assert not _missing(mod), (p.name, ident)


def _missing(mod: str) -> bool:
    try:
        return importlib.util.find_spec(mod) is None
    except ModuleNotFoundError:
        return True


@pytest.mark.slow
def test_the_api_reference_builds_strictly(tmp_path):
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                          "-d", str(tmp_path / "site")], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-4000:]
    pages = {p: (tmp_path / "site" / p / "index.html").read_text() for p in ("robots", "solvers", "formulations",
                                                                            "control_laws", "results")}
    for page, names in {"robots": ("model.loader.load_robot", "model.robot.RobotModel", "profiles.load_profile"),
                        "solvers": ("solvers.backends.QPBackend", "solvers.backends.make_backend",
                                    "solvers.qp.PlanSolver", "solvers.hqp.HierarchicalQP"),
                        "formulations": ("formulations.idk.solve_ik", "formulations.idk.IKSolver",
                                         "formulations.inverse_dynamics.InverseDynamics",
                                         "formulations.multi_objective.MultiObjectiveOSC",
                                         "formulations.actuated.ActuatedInverseDynamics",
                                         "controller.WholeBodyController"),
                        "control_laws": ("control_laws.joint_space.ComputedTorque",
                                         "control_laws.operational_space.OperationalSpaceController",
                                         "control_laws.floating_base.support_consistent_torque"),
                        "results": ("solution.Solution", "contact_forces.ContactForces", "errors.InputError",
                                    "_log.TickLog")}.items():
        for n in names:  # (mkdocstrings' heading ids: the object's full path)
            assert f'id="wbc.{n}"' in pages[page], (page, n)
    # the docstrings' math and units come through (not only the signatures)
    assert "min_x  1/2 x^T H x + f^T x" in pages["solvers"].replace("&nbsp;", " ")
