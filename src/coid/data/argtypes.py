"""Argument types that every subcommand shares, refused by argparse in one line."""

from __future__ import annotations

import argparse


def at_least(low, kind=int, below=None):
    """An argparse type: a number of ``kind`` that is >= ``low`` (and < ``below`` where given),
    refused in one line otherwise."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (value >= low) or (below is not None and not value < below):  # NaN fails too
            bound = f">= {low}" + (f" and < {below}" if below is not None else "")
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse
