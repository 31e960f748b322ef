"""The command line's method arguments, shared by every subcommand that runs a matcher."""

from __future__ import annotations

import argparse
import json

from coid.matchers.base import Matcher
from coid.matchers.registry import get_matcher


def parse_option(text: str) -> tuple[str, object]:
    """``KEY=VALUE``, the value read as JSON where it parses (``true``, ``3``, ``{...}``) and as
    a string otherwise."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        return key, json.loads(value)
    except ValueError:
        return key, value


def add_method_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threshold", type=float, help="use this gate/θ instead of fitting one")
    p.add_argument("--checkpoint", help="weights for a learned method (default: the shipped ones)")
    p.add_argument("--assignment", choices=("clipped", "filter-after"),
                   help="learning-free matchers: gate inside the Hungarian (default) or after")
    p.add_argument("--option", type=parse_option, action="append", default=[], metavar="KEY=VALUE",
                   help="a method option, e.g. rotate=true (repeatable; an unknown one is "
                   "refused with the list of valid ones)")


def matcher_from_args(name: str, args) -> Matcher:
    """The matcher ``name`` with the options, checkpoint and assignment the arguments give."""
    kwargs = dict(args.option)
    if getattr(args, "assignment", None):
        kwargs["assignment"] = args.assignment
    if getattr(args, "checkpoint", None):
        kwargs["checkpoint"] = args.checkpoint
    return get_matcher(name, **kwargs)
