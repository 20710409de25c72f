"""argparse types shared by ``wbc`` (:mod:`wbc.cli`) and ``wbc sweep`` (:mod:`wbc.sweep.cli`): each
turns a bad argument into one clear ``ArgumentTypeError`` naming the option's meaning."""

from __future__ import annotations

import argparse


def int_arg(minimum: int, what: str):
    """An argparse type: a whole number >= ``minimum`` (else one clear error naming ``what``)."""
    def parse(s: str) -> int:
        try:
            n = int(s)
        except ValueError:
            n = None
        if n is None or n < minimum:
            raise argparse.ArgumentTypeError(f"{what} must be a whole number >= {minimum}, got {s!r}")
        return n
    return parse
