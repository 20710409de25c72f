"""Smoke test of the benchmark driver, wbc side only (no peer venvs, no timing assertions)."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_run_quick_wbc_only(tmp_path):
    res = tmp_path / "RESULTS.md"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--wbc-only",
           "--rounds", "1", "--steps", "40", "--warmup", "5",
           "--problems", "solo12_balance,solo12_trot,ur5_ik", "--results", str(res), "--no-trot",
           "--no-walk"]  # (the closed-loop ticks: 10 s walks of talos and g1, 70 s here, checked elsewhere)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = proc.stdout
    for prob in ("solo12_balance", "solo12_trot", "ur5_ik"):
        assert f"### {prob}" in out
    rows = re.findall(r"^\| (wbc [a-z]+/[a-z]+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \| (\w+) \|", out, re.M)
    assert len(rows) >= 3 * 2
    for label, med, p90, mx, sane in rows:
        vals = [float(med), float(p90), float(mx)]
        assert all(math.isfinite(v) and v > 0 for v in vals), (label, vals)
        assert sane == "True", label
    assert "per-part cost" in out
    assert res.exists() and "### solo12_balance" in res.read_text()
