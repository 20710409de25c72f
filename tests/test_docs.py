"""docs/tutorial.md and docs/coming_from.md run: every ```python block is executed, in order, in one
namespace (the docs' own asserts check what their text claims). docs/theory.md has the sections the code cites."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(name: str) -> list[str]:
    return _BLOCK.findall((DOCS / name).read_text())


def test_tutorial_has_the_promised_steps():
    blocks = _blocks("tutorial.md")
    assert len(blocks) == 6
    text = "\n".join(blocks)
    for needle in ("load_robot", "class FrameHeightTask(Task)", "CollisionAvoidance", "InverseDynamics",
                   "LocomotionController", "MujocoPlant"):
        assert needle in text


@pytest.mark.slow
def test_tutorial_code_blocks_run_in_order(capsys):
    ns: dict = {"__name__": "tutorial"}
    for i, code in enumerate(_blocks("tutorial.md")):
        try:
            exec(compile(code, f"docs/tutorial.md block {i + 1}", "exec"), ns)
        except Exception as exc:  # name the block in the failure
            raise AssertionError(f"docs/tutorial.md block {i + 1} failed: {exc!r}") from exc
    out = capsys.readouterr().out
    assert "reach error after 2 s" in out and "after 1.0 s: base at" in out


def test_coming_from_mappings_run_and_hold():
    """docs/coming_from.md's blocks run in order, in one namespace: each asserts a mapping from Pink,
    mink or TSID by its definition against Pinocchio (Pink's gain is a fraction per step: wbc gain =
    pink_gain / dt; a cost weighs the residual: weight = cost**2; limit gains are fractions per step
    in both; body-frame errors are R^T times wbc's world-aligned ones; TSID's Kp / Kd)."""
    blocks = _blocks("coming_from.md")
    text = "\n".join(blocks)
    for needle in ("pink_gain / dt", "cost_a**2", "JointLimits(robot, gain=g)", "pin.log6", "kp * ("):
        assert needle in text, needle
    ns: dict = {"__name__": "coming_from"}
    for i, code in enumerate(blocks):
        try:
            exec(compile(code, f"docs/coming_from.md block {i + 1}", "exec"), ns)
        except Exception as exc:  # name the block in the failure
            raise AssertionError(f"docs/coming_from.md block {i + 1} failed: {exc!r}") from exc


def test_coming_from_maps_gains_by_their_units():
    """The tables say ``gain=pink_gain / dt`` (Pink's and mink's gains are fractions per step, wbc's in
    1/s), not a one-to-one gain (on main: "the task's `gain=`")."""
    text = (DOCS / "coming_from.md").read_text()
    assert "gain=pink_gain / dt" in text and "gain=mink_gain / dt" in text
    assert "weight=cost**2" in text


def _sections(text: str) -> set[str]:
    return set(re.findall(r"^#{2,4} §(\d+(?:\.\d+)*) ", text, re.M))


def test_theory_sections_cited_by_the_code_exist():
    """Every ``docs/theory.md §N`` in wbc/ and tests/ names a heading of docs/theory.md."""
    have = _sections((DOCS / "theory.md").read_text())
    root = DOCS.parent
    cited = {}
    for path in [*root.joinpath("wbc").rglob("*.py"), *root.joinpath("tests").rglob("*.py")]:
        text = path.read_text()
        for m in re.finditer(r"docs/theory\.md ((?:§\d+(?:\.\d+)*(?:\s*(?:-|,|/|and)\s*)?)+)", text):
            for sec in re.findall(r"§(\d+(?:\.\d+)*)", m.group(1)):
                cited.setdefault(sec, path.relative_to(root).as_posix())
    missing = {s: f for s, f in cited.items() if s not in have}
    assert not missing, f"cited sections not in docs/theory.md: {missing}"
    assert {"8.1", "8.2", "8.3"} <= set(cited)  # the collision rows cite the dampers


def test_theory_section_numbers_are_consistent():
    """Subsections sit under their section (§2.3 under §2) and none is numbered twice."""
    text = (DOCS / "theory.md").read_text()
    heads = re.findall(r"^#{2,4} §(\d+(?:\.\d+)*) ", text, re.M)
    assert len(heads) == len(set(heads))
    seen: set[str] = set()
    for h in heads:
        parent = h.rsplit(".", 1)[0] if "." in h else None
        assert parent is None or parent in seen, f"§{h} comes before §{parent}"
        seen.add(h)
