"""Isolated virtual environments for the peer libraries of the benchmarks.

The peers (TSID, PlaCo, Pink) need Pinocchio versions that cannot live in
the main venv (pin 4.1), so each gets its own venv under
``benchmarks/.venvs/<name>`` (git-ignored).  ``ensure_venv(name)`` creates
it when missing and returns the path of its python interpreter.

The venvs do not install example-robot-data: the benchmark driver locates
URDF/SRDF files with the main venv's ``example_robot_data`` package
(see :func:`robot_files`) and passes absolute paths to the peer scripts.

Recipes (exact pins that resolved and ran, see benchmarks/peers/README.md):

* ``tsid``  : tsid 1.7.1 + pin 3.4.0   (tsid 1.10 aborts with pin 4.x)
* ``placo`` : placo 0.9.3 + pin 3.7.0 + cmeel-urdfdom 4.0.1 + cmeel-tinyxml2 10.0.0
* ``pink``  : pin-pink 4.4.0 + pin 4.1.0 + daqp (qpsolvers backend)

Usage from a shell::

    python benchmarks/_venvs.py tsid placo pink     # create (idempotent)
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

VENV_ROOT = Path(__file__).resolve().parent / ".venvs"

# name -> (pip requirements, python import check)
RECIPES: dict[str, dict] = {
    "tsid": {
        "requirements": [
            "tsid==1.7.1",
            "pin==3.4.0",
            # pin 3.4 wheels link liburdfdom 4.0 / tinyxml2 10; pip would
            # otherwise pick cmeel-urdfdom 6 and pinocchio fails to import.
            "cmeel-urdfdom==4.0.1",
            "cmeel-tinyxml2==10.0.0",
            "numpy>=2,<3",
        ],
        "check": "import pinocchio, tsid; from importlib.metadata import version; print(version(\"tsid\"), pinocchio.__version__)",
    },
    "placo": {
        "requirements": [
            "placo==0.9.3",
            "pin==3.7.0",
            "cmeel-urdfdom==4.0.1",
            "cmeel-tinyxml2==10.0.0",
            "numpy>=2,<3",
        ],
        "check": "import pinocchio, placo; print(pinocchio.__version__)",
    },
    "pink": {
        "requirements": [
            "pin-pink==4.4.0",
            "pin==4.1.0",
            "daqp==0.11.0",
            "qpsolvers>=4.3.1",
            "numpy>=2,<3",
        ],
        "check": "import pinocchio, pink, daqp; print(pink.__version__, pinocchio.__version__)",
    },
}


class VenvError(RuntimeError):
    """Creating or checking a peer venv failed."""


def _stamp(name: str) -> str:
    spec = json.dumps(RECIPES[name]["requirements"], sort_keys=True)
    return hashlib.sha256(spec.encode()).hexdigest()[:16]


def venv_python(name: str) -> Path:
    return VENV_ROOT / name / "bin" / "python"


def _run(cmd: list[str], what: str, log: Path) -> None:
    with log.open("a") as fh:
        fh.write("$ " + " ".join(map(str, cmd)) + "\n")
        fh.flush()
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        tail = "\n".join(log.read_text().splitlines()[-30:])
        raise VenvError(
            f"{what} failed (exit {proc.returncode}); full log: {log}\n--- last lines ---\n{tail}"
        )


def ensure_venv(name: str, *, base_python: str | None = None, quiet: bool = True) -> Path:
    """Create ``benchmarks/.venvs/<name>`` if needed and return its python.

    Idempotent: a venv whose stamp matches the recipe and whose import check
    passes is reused untouched.  A stale or broken one is rebuilt.
    """
    if name not in RECIPES:
        raise VenvError(f"unknown peer venv {name!r}; known: {sorted(RECIPES)}")
    recipe = RECIPES[name]
    root = VENV_ROOT / name
    py = venv_python(name)
    stamp_file = root / ".wbc-recipe"
    if py.exists() and stamp_file.exists() and stamp_file.read_text().strip() == _stamp(name):
        return py

    VENV_ROOT.mkdir(parents=True, exist_ok=True)
    log = VENV_ROOT / f"{name}.log"
    log.write_text("")
    base = base_python or sys.executable
    if not py.exists():
        # --clear: a half-created folder from an interrupted run is reset.
        _run([base, "-m", "venv", "--clear", str(root)], f"creating venv {name}", log)
    pip = [str(py), "-m", "pip", "install", "--disable-pip-version-check"]
    if quiet:
        pip.append("-q")
    _run(pip + list(recipe["requirements"]), f"pip install for venv {name!r}", log)
    proc = subprocess.run([str(py), "-c", recipe["check"]], capture_output=True, text=True)
    if proc.returncode != 0:
        raise VenvError(
            f"venv {name!r} installed but its import check failed "
            f"(exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
        )
    stamp_file.write_text(_stamp(name) + "\n")
    return py


def robot_files(robot: str) -> dict:
    """Absolute URDF/SRDF paths and package dirs of an example-robot-data robot.

    Runs in the *main* venv (which has example_robot_data); the result is
    what the peer scripts take as ``--urdf``, ``--srdf`` and ``--package-dir``.
    """
    import example_robot_data as erd

    loader_cls = {
        "solo12": erd.robots_loader.Solo12Loader,
        "talos": erd.robots_loader.TalosLoader,
        "ur5": erd.robots_loader.UR5Loader,
    }[robot]
    loader = loader_cls()
    urdf = Path(loader.df_path).resolve()
    srdf = Path(loader.srdf_path).resolve() if getattr(loader, "srdf_path", None) else None
    model_path = Path(loader.model_path).resolve()
    return {
        "urdf": str(urdf),
        "srdf": str(srdf) if srdf and srdf.exists() else None,
        # package://<name>/... is resolved against these dirs
        "package_dirs": [str(model_path), str(model_path.parent), str(model_path.parent.parent)],
        "free_flyer": bool(getattr(loader, "free_flyer", False)),
        "ref_posture": getattr(loader, "ref_posture", None),
    }


def peer_args(robot: str) -> list[str]:
    """Command-line arguments giving a peer script the files of ``robot``."""
    f = robot_files(robot)
    args = ["--urdf", f["urdf"]]
    if f["srdf"]:
        args += ["--srdf", f["srdf"]]
    for d in f["package_dirs"]:
        args += ["--package-dir", d]
    return args


if __name__ == "__main__":
    names = sys.argv[1:] or sorted(RECIPES)
    failed = []
    for n in names:
        try:
            print(n, ensure_venv(n, quiet=False), flush=True)
        except VenvError as exc:
            print(f"{n}: FAILED\n{exc}", file=sys.stderr, flush=True)
            failed.append(n)
    sys.exit(1 if failed else 0)
