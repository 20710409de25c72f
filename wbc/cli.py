"""Command line: ``wbc run STACK``, ``wbc robots``, ``wbc stacks``, ``wbc info ROBOT``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import WbcError


def _command(s: str) -> tuple[float, float, float]:
    try:
        parts = [float(x) for x in s.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--command must be vx,vy,wz numbers, got {s!r}") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"--command must have 3 numbers vx,vy,wz, got {s!r}")
    return parts[0], parts[1], parts[2]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="wbc", description="Whole-body control for legged robots and arms")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="simulate a stack (tasks/*.toml) on a robot in MuJoCo")
    r.add_argument("stack", help="stack name (wbc stacks lists them) or a .toml path")
    r.add_argument("--robot", help="robot profile (default: the stack's)")
    r.add_argument("--duration", type=float, help="seconds (default: the stack's)")
    r.add_argument("--command", type=_command, help="vx,vy,wz (m/s, m/s, rad/s)")
    r.add_argument("--out", type=Path, help="output folder (default runs/<stack>-<robot>/)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--live", action="store_true", help="also show a live meshcat viewer")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("robots", help="list robot profiles")
    sub.add_parser("stacks", help="list stacks")
    i = sub.add_parser("info", help="print a robot's model summary")
    i.add_argument("robot")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "robots":
            from .profiles import list_profiles, load_profile

            for n in list_profiles():
                p = load_profile(n)
                print(f"{n:10s} {p.description}")
            return 0
        if args.cmd == "stacks":
            from .scenario import list_scenarios, load_scenario

            for n in list_scenarios():
                print(f"{n:12s} {load_scenario(n).description}")
            return 0
        if args.cmd == "info":
            from .model.loader import load_robot

            print(load_robot(args.robot).summary())
            return 0
        from .run import simulate
        from .scenario import load_scenario

        sc = load_scenario(args.stack)
        robot = args.robot or sc.robot
        out = args.out if args.out is not None else Path("runs") / f"{sc.name}-{robot}"
        if args.out is not None and not out.parent.exists():
            print(f"wbc: error: output folder parent {out.parent} does not exist", file=sys.stderr)
            return 2
        print(f"wbc run {sc.name}: robot {robot}, {args.duration or sc.duration:g} s -> {out}/")
        s = simulate(sc, robot_name=robot, duration=args.duration, command=args.command, out_dir=out,
                     seed=args.seed, live=args.live, progress=not args.quiet)
        ms = s["mean_speed"]
        cs = s["commanded_speed"]
        print(f"  {'FELL' if s['fell'] else 'ok'}: {s['duration_s']:.2f} s, distance {s['distance_m']:.2f} m, "
              f"mean speed vx {ms['vx']:.3f} (cmd {cs['vx']:.3f}) vy {ms['vy']:.3f} wz {ms['wz']:.3f}")
        bh = s["base_height"]
        print(f"  base height {bh['min']:.3f}..{bh['max']:.3f} m, solver failures {s['solver_failures']}, "
              f"max |tau|/limit {s['max_tau_over_limit']:.2f}, contact switches {s['contact_switches']}")
        st = s["step_time_us"]
        print(f"  control step median {st['median']:.0f} us, p90 {st['p90']:.0f} us; wall {s['wall_time_s']:.1f} s")
        print(f"  wrote {out}/playback.html, plots.png, summary.json")
        if "--json" in (argv or []):
            print(json.dumps(s))
        return 1 if s["fell"] else 0
    except (WbcError, ValueError) as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
