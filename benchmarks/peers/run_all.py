"""Run every peer benchmark in its own venv and print a summary table.

Run from the main venv (it locates the robots with example_robot_data)::

    python benchmarks/peers/run_all.py [--steps 2000] [--warmup 200] [--out benchmarks/out/peers]
        [--only tsid:solo12_balance,pink:ur5_ik]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import _venvs  # noqa: E402

# (venv / library, problem, robot)
PEER_PROBLEMS = [
    ("tsid", "solo12_balance", "solo12"),
    ("tsid", "solo12_balance_tau", "solo12"),
    ("tsid", "solo12_trot", "solo12"),
    ("tsid", "talos_balance", "talos"),
    ("placo", "solo12_balance", "solo12"),
    ("pink", "ur5_ik", "ur5"),
    ("pink", "solo12_ik", "solo12"),
]


def run_peer(lib: str, problem: str, robot: str, out: Path, steps: int, warmup: int,
             dump_steps: str = "0") -> dict:
    py = _venvs.ensure_venv(lib)
    out.mkdir(parents=True, exist_ok=True)
    js = out / f"{lib}_{problem}.json"
    cmd = [str(py), str(HERE / f"{lib}_bench.py"), "--problem", problem,
           "--steps", str(steps), "--warmup", str(warmup), "--json", str(js),
           "--dump-steps", dump_steps] + _venvs.peer_args(robot)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 2) or not js.exists():
        raise RuntimeError(f"{lib} {problem} failed (exit {proc.returncode}):\n"
                           f"{proc.stdout}\n{proc.stderr}")
    return json.loads(js.read_text())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--out", default=str(HERE.parent / "out" / "peers"))
    ap.add_argument("--only", default="", help="comma-separated lib:problem")
    a = ap.parse_args()
    only = {s.strip() for s in a.only.split(",") if s.strip()}
    print(f"{'library':8} {'problem':20} {'median us':>10} {'p90 us':>9}  sane  versions")
    for lib, problem, robot in PEER_PROBLEMS:
        if only and f"{lib}:{problem}" not in only:
            continue
        d = run_peer(lib, problem, robot, Path(a.out), a.steps, a.warmup)
        t = d["timing"]["step"]
        v = ", ".join(f"{k} {val}" for k, val in d["versions"].items() if k not in ("python", "numpy"))
        print(f"{lib:8} {problem:20} {t['median_us']:10.1f} {t['p90_us']:9.1f}  {str(d['sane']):5} {v}",
              flush=True)


if __name__ == "__main__":
    main()
