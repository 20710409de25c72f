"""Benchmark driver: wbc vs TSID / PlaCo / Pink on the problems of benchmarks/peers/README.md.

    python benchmarks/run.py [--quick] [--wbc-only] [--rounds 3] [--steps N] [--warmup N]
                             [--results benchmarks/RESULTS.md] [--scaling]

wbc runs in this process (main venv); each peer runs as its own process with
the python of its venv (``_venvs.ensure_venv``).  Runs are interleaved
A B A B: every round runs each wbc variant then each peer for each problem,
and the per-step samples of all rounds are pooled.  Prints one table per
problem (median / p90 / max per step, ratio wbc / peer on the median), the
per-part cost of wbc (median fill and solve of ``Solution.fill_us`` / ``solve_us``), the TSID-vs-wbc
agreement at step 0 (solo12_balance, equal mode) and writes RESULTS.md.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import platform
import subprocess
import sys
from importlib.metadata import version as dist_version
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "peers"))
sys.path.insert(0, str(HERE.parent))
import _venvs  # noqa: E402
import wbc_problems as WP  # noqa: E402

PEERS = {  # problem -> peer libraries
    "solo12_balance": ["tsid", "placo"],
    "solo12_balance_tau": ["tsid"],
    "solo12_trot": ["tsid"],
    "talos_balance": ["tsid"],
    "ur5_ik": ["pink"],
    "solo12_ik": ["pink"],
}
QUICK_PROBLEMS = ["solo12_balance", "solo12_balance_tau", "solo12_trot", "talos_balance", "ur5_ik", "solo12_ik"]
# (mode, back end, fill): "kernel" is the compiled fill (wbc._kernel), "python" the reference fill
# (WBC_KERNEL=0, read when the problem's robot and plan are built)
DYN_VARIANTS = [("equal", "daqp", "kernel"), ("equal", "daqp", "python"), ("priority", "daqp", "kernel"),
                ("priority", "daqp", "python"), ("equal", "proxsuite", "kernel"), ("priority", "proxsuite", "kernel")]
QUICK_DYN_VARIANTS = [("equal", "daqp", "kernel"), ("equal", "daqp", "python"), ("priority", "daqp", "kernel"),
                      ("priority", "daqp", "python"), ("equal", "proxsuite", "kernel")]
IK_VARIANTS = [("equal", "daqp", "kernel"), ("equal", "daqp", "python"), ("priority", "daqp", "kernel")]


def run_peer(lib, problem, out: Path, steps, warmup):
    py = _venvs.ensure_venv(lib)
    out.mkdir(parents=True, exist_ok=True)
    js = out / f"{lib}_{problem}.json"
    if js.exists():
        js.unlink()
    cmd = [str(py), str(HERE / "peers" / f"{lib}_bench.py"), "--problem", problem,
           "--steps", str(steps), "--warmup", str(warmup), "--json", str(js),
           "--dump-steps", "0"] + _venvs.peer_args(WP.ROBOT_OF[problem])
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 2) or not js.exists():
        raise RuntimeError(f"{lib} {problem} failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return json.loads(js.read_text())


def stats(ns):
    a = np.asarray(ns, float) / 1e3
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(a.max()),
            "n": int(a.size)}


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    vers = {}
    for pkg in ["pin", "numpy", "daqp", "proxsuite", "qpsolvers"]:
        try:
            vers[pkg] = dist_version(pkg)
        except Exception:
            vers[pkg] = "-"
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "versions": vers,
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


@contextlib.contextmanager
def kernel_fill(fill: str):
    """WBC_KERNEL for the duration of the block: "kernel" (the compiled fill) or "python" (the
    reference fill); read when a problem's robot and plan are built."""
    saved = os.environ.get("WBC_KERNEL")
    os.environ["WBC_KERNEL"] = "1" if fill == "kernel" else "0"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("WBC_KERNEL", None)
        else:
            os.environ["WBC_KERNEL"] = saved


def trot_tick(duration: float) -> list[str]:
    """The `wbc run trot` tick (planning + model update + QP) from closed-loop runs in MuJoCo, with the
    compiled fill and with the Python fill (WBC_KERNEL=0)."""
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    out = ["## `wbc run trot` tick (solo12, MuJoCo, 1 kHz; planning + robot.update + QP)\n",
           "| fill | simulated | fell | mean vx (cmd 0.3) | median | p90 | p99 | max |",
           "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |"]
    for fill in ("kernel", "python"):
        with kernel_fill(fill):
            sm = simulate(load_scenario("trot"), duration=duration, progress=False, write_files=False)
        st = sm["step_time_us"]
        out.append(f"| {fill} | {duration:g} s | {sm['fell']} | {sm['mean_speed']['vx']:.3f} | "
                   f"{st['median']:.1f} | {st['p90']:.1f} | {st.get('p99', float('nan')):.1f} | {st['max']:.1f} |")
    return out + [""]


NOTES = "## Notes"  #: RESULTS.md from its first heading starting so on is hand-written: kept


def _kept_notes(path: Path) -> str:
    """The hand-written part of an existing RESULTS.md (from its first ``## Notes`` heading on), which
    a run keeps below the tables it regenerates ("" when there is none)."""
    if not path.exists():
        return ""
    text = path.read_text()
    i = text.find("\n" + NOTES)
    return "" if i < 0 else text[i:].lstrip("\n").join(["\n", ""])


def walk_tick(duration: float, quick: bool, tsid_talos: float | None) -> list[str]:
    """The `wbc run walk` tick (footsteps + DCM + swing + robot.update + QP, strict levels) and the
    run's wall time, from closed-loop humanoid runs in MuJoCo at 1 kHz; beside it TSID's Talos step
    (the talos_balance problem above: a standing whole-body QP, TSID has no walking controller)."""
    from wbc.run_humanoid import simulate_humanoid
    from wbc.scenario import load_scenario

    out = ["## `wbc run walk` tick (MuJoCo, 1 kHz; footsteps + DCM + swing + robot.update + QP)\n",
           "| robot | fill | simulated | fell | mean vx (cmd) | median | p99 | max | wall time | "
           "median / TSID talos_balance |",
           "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    runs = [("talos", "kernel", duration), ("talos", "python", 3.0 if quick else duration), ("g1", "kernel", duration)]
    for robot, fill, dur in runs:
        with kernel_fill(fill):
            sm = simulate_humanoid(load_scenario("walk"), robot_name=robot, duration=dur, progress=False,
                                   write_files=False)
        st = sm["step_time_us"]
        vx, cmd = sm["mean_speed"]["vx"], sm["commanded_speed"]["vx"]
        ratio = f"{st['median'] / tsid_talos:.2f}" if tsid_talos else "-"
        out.append(f"| {robot} | {fill} | {dur:g} s | {sm['fell']} | {vx:.3f} ({cmd:g}) | {st['median']:.0f} | "
                   f"{st['p99']:.0f} | {st['max']:.0f} | {sm['wall_time_s']:.1f} s | {ratio} |")
    if tsid_talos:
        out.append(f"\nTSID talos_balance step (median, this run): {tsid_talos:.1f} us.")
    return out + [""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few hundred steps, a subset of problems")
    ap.add_argument("--wbc-only", action="store_true", help="skip the peers (no peer venvs needed)")
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=None)
    ap.add_argument("--problems", default="", help="comma-separated subset")
    ap.add_argument("--scaling", action="store_true", help="time vs number of levels (solo12_balance)")
    ap.add_argument("--results", default=str(HERE / "RESULTS.md"), help="markdown output ('' = none)")
    ap.add_argument("--out", default=str(HERE / "out" / "run"))
    ap.add_argument("--no-trot", action="store_true", help="skip the closed-loop `wbc run trot` tick")
    ap.add_argument("--no-walk", action="store_true", help="skip the closed-loop `wbc run walk` tick")
    a = ap.parse_args(argv)
    steps = a.steps or (300 if a.quick else 2000)
    warmup = a.warmup if a.warmup is not None else (30 if a.quick else 200)
    rounds = a.rounds or (2 if a.quick else 3)
    problems = [p for p in a.problems.split(",") if p] or (QUICK_PROBLEMS if a.quick else WP.PROBLEMS)
    dyn_variants = QUICK_DYN_VARIANTS if a.quick else DYN_VARIANTS

    samples: dict = {}  # (problem, label) -> list of ns
    levels: dict = {}  # (problem, label) -> {level: [median us per round]}
    sane: dict = {}
    firsts: dict = {}
    peer_versions: dict = {}
    for rnd in range(rounds):
        for prob in problems:
            variants = IK_VARIANTS if prob in WP.IK_PROBLEMS else dyn_variants
            for mode, be, fill in variants:
                label = f"wbc {mode}/{be}" + ("" if fill == "kernel" else " (python fill)")
                with kernel_fill(fill):
                    d = WP.run_problem(prob, mode, be, steps, warmup)
                samples.setdefault((prob, label), []).extend(d["raw_ns"]["step"])
                for k, v in d["levels_us"].items():
                    levels.setdefault((prob, label), {}).setdefault(k, []).append(v)
                sane[(prob, label)] = sane.get((prob, label), True) and d["sane"]
                if d["failures"]:
                    print(f"  {prob} {label}: {d['n_failures']} check failures, e.g. {d['failures'][0]}",
                          file=sys.stderr)
                firsts[(prob, label)] = d["first"]
                print(f"[round {rnd + 1}/{rounds}] {prob:20s} {label:24s} median "
                      f"{d['timing']['step']['median_us']:9.1f} us  sane={d['sane']}", flush=True)
            if a.wbc_only:
                continue
            for lib in PEERS[prob]:
                d = run_peer(lib, prob, Path(a.out), steps, warmup)
                label = lib
                samples.setdefault((prob, label), []).extend(d["raw_ns"]["step"])
                sane[(prob, label)] = sane.get((prob, label), True) and d["sane"]
                firsts[(prob, label)] = d.get("solutions", {}).get("0")
                peer_versions[lib] = {k: v for k, v in d["versions"].items()}
                print(f"[round {rnd + 1}/{rounds}] {prob:20s} {label:24s} median "
                      f"{d['timing']['step']['median_us']:9.1f} us  sane={d['sane']}", flush=True)

    md = []
    info = machine()
    md.append("# wbc benchmarks vs TSID / PlaCo / Pink\n")
    md.append(f"Generated by `python benchmarks/run.py {' '.join(argv if argv is not None else sys.argv[1:])}` "
              f"on {info['date']}.\n")
    md.append(f"* machine: {info['cpu']}, {info['cores']} cores (shared with other jobs), python {info['python']}")
    md.append("* main venv: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    for lib, v in peer_versions.items():
        md.append(f"* {lib} venv: " + ", ".join(f"{k} {val}" for k, val in v.items()))
    md.append(f"* {rounds} interleaved rounds x {steps} timed steps (+{warmup} warmup) per variant; "
              "samples pooled over rounds. Times in us per control step (wbc: robot.update + solve).\n")
    md.append("Problem definitions: benchmarks/peers/README.md; wbc side: benchmarks/wbc_problems.py "
              "(equal = one weighted level like TSID; priority = [CoM, swing] > [orientation] > "
              "[posture + force reg]). wbc contacts use mu_wbc = mu / cos(pi/4), which makes wbc's inscribed "
              "4-face pyramid (faces along the tangent axes) exactly TSID's box |f_x|, |f_y| <= mu f_z.\n")
    out_lines = []
    for prob in problems:
        rows = [(lab, samples[(p, lab)]) for (p, lab) in samples if p == prob]
        peers = [lab for lab, _ in rows if not lab.startswith("wbc")]
        ref = peers[0] if peers else None
        ref_med = stats(samples[(prob, ref)])["median"] if ref else None
        hdr = f"| variant | median | p90 | max | sane |" + (f" median / {ref} |" if ref else "")
        sep = "| --- | ---: | ---: | ---: | --- |" + (" ---: |" if ref else "")
        tab = [f"### {prob}\n", hdr, sep]
        for lab, ns in rows:
            s = stats(ns)
            line = f"| {lab} | {s['median']:.1f} | {s['p90']:.1f} | {s['max']:.1f} | {sane[(prob, lab)]} |"
            if ref:
                line += f" {s['median'] / ref_med:.2f} |"
            tab.append(line)
        tab.append("")
        out_lines += tab
    print("\n".join(out_lines))
    md += out_lines

    # per-part breakdown
    lv = ["## wbc per-part cost (median us, mean over rounds; fill = plan fill incl. the frame gather, "
          "solve = the solver call and the hard-row check, rest = step median - fill - solve = "
          "robot.update + named blocks + bookkeeping)\n",
          "| problem | variant | " + "parts (name: us) | fill + solve | rest |", "| --- | --- | --- | ---: | ---: |"]
    for (prob, lab), d in levels.items():
        parts = {k: float(np.mean(v)) for k, v in d.items()}
        tot = sum(parts.values())
        med = stats(samples[(prob, lab)])["median"]
        lv.append(f"| {prob} | {lab} | " + ", ".join(f"{k}: {v:.0f}" for k, v in parts.items())
                  + f" | {tot:.0f} | {med - tot:.0f} |")
    lv.append("")
    print("\n".join(lv))
    md += lv

    # agreement with TSID at step 0
    t = firsts.get(("solo12_balance", "tsid"))
    w = firsts.get(("solo12_balance", "wbc equal/daqp"))
    if t and w:
        du = float(np.max(np.abs(np.asarray(t["dv"]) - w["udot"])))
        dtau = float(np.max(np.abs(np.asarray(t["tau"]) - w["tau"])))
        dF = max(float(np.max(np.abs(np.asarray(t["forces"][fr]) - w["forces"][fr]))) for fr in w["forces"])
        fl_t, fl_w = np.asarray(t["forces"]["FL_FOOT"]), w["forces"]["FL_FOOT"]
        ag = ["## Agreement TSID vs wbc, solo12_balance, equal mode (daqp), step 0\n",
              f"* max |udot diff| = {du:.3g}, max |F diff| = {dF:.3g} N, max |tau diff| = {dtau:.3g} Nm",
              f"* FL_FOOT force: TSID {np.round(fl_t, 4).tolist()}, wbc {np.round(fl_w, 4).tolist()}",
              "* wbc contacts built with mu_wbc = mu / cos(pi/4) (the same box as TSID's pyramid; friction is inactive at this state, max |f_t|/f_n 0.14 < 0.7).\n"]
        print("\n".join(ag))
        md += ag

    if a.scaling:
        sc = ["## Scaling: solo12_balance, number of user levels (median / p90 us per step)\n",
              "| user levels | daqp median | daqp p90 | proxsuite median | proxsuite p90 |",
              "| ---: | ---: | ---: | ---: | ---: |"]
        for n in range(1, 6):
            cells = []
            for be in ("daqp", "proxsuite"):
                d = WP.run_problem("solo12_balance", "levels", be, min(steps, 300), warmup, n_levels=n)
                s = stats(d["raw_ns"]["step"])
                cells += [f"{s['median']:.1f}", f"{s['p90']:.1f}"]
            sc.append(f"| {n} | " + " | ".join(cells) + " |")
        sc.append("")
        print("\n".join(sc))
        md += sc

    if not a.no_trot:
        tr = trot_tick(2.0 if a.quick else 10.0)
        print("\n".join(tr))
        md += tr

    if not a.no_walk:
        ts = samples.get(("talos_balance", "tsid"))
        wk = walk_tick(10.0, a.quick, stats(ts)["median"] if ts else None)
        print("\n".join(wk))
        md += wk

    if a.results:
        Path(a.results).write_text("\n".join(md) + "\n" + _kept_notes(Path(a.results)))
        print(f"wrote {a.results}")
    bad = [k for k, v in sane.items() if not v]
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
