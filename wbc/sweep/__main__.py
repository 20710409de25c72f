"""``python -m wbc.sweep SPEC.toml ...`` (the same as ``wbc sweep SPEC.toml ...``)."""

from __future__ import annotations

import argparse
import sys

from .cli import HELP, add_arguments, run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m wbc.sweep", description=HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
