"""The command line's method arguments, shared by every subcommand that runs a matcher."""

from __future__ import annotations

import argparse
import json

from coid.data.extras import install_hint
from coid.matchers.base import Matcher
from coid.matchers.registry import get_matcher, method_names, needs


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


def method_help(prefix: str = "") -> str:
    """``--method``'s help: the methods, and where to see what each needs."""
    return f"{prefix}one of {', '.join(method_names())} (coid methods: what each needs)"


def add_method_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threshold", type=float, help="use this gate/θ instead of fitting one")
    p.add_argument("--checkpoint", help="weights for a learned method (default: the shipped ones)")
    p.add_argument("--assignment", choices=("clipped", "filter-after"),
                   help="learning-free matchers: gate inside the Hungarian (default) or after")
    p.add_argument("--option", type=parse_option, action="append", default=[], metavar="KEY=VALUE",
                   help="a method option, e.g. rotate=true (repeatable; an unknown one is "
                   "refused with the list of valid ones)")
    p.add_argument("--runtime", choices=("torch", "onnx"), help="dmgm, dmgm-nognss: run the "
                   "network in torch (default) or ONNX Runtime (exported to a cache on first "
                   "use; --checkpoint X.onnx takes an export; the 'deploy' extra)")


def matcher_from_args(name: str, args) -> Matcher:
    """The matcher ``name`` with the options, checkpoint and assignment the arguments give."""
    kwargs = dict(args.option)
    if getattr(args, "assignment", None):
        kwargs["assignment"] = args.assignment
    if getattr(args, "checkpoint", None):
        kwargs["checkpoint"] = args.checkpoint
    if getattr(args, "runtime", None):
        kwargs["runtime"] = args.runtime
    return get_matcher(name, **kwargs)


def needs_lines() -> list[str]:
    """One line per method: what it needs of each observation, and of the install."""
    lines = []
    for name in method_names():
        n = needs(name)
        text = f"{name:<18} needs {', '.join(n['inputs'])}"
        if not n["known"]:
            text += " (the rest shows once its extra is installed)"
        if n["optional"]:
            text += f"; reads {', '.join(n['optional'])} where given"
        if n["extra"]:
            text += f"; the '{n['extra']}' extra"
        lines.append(text)
    return lines


def add_parser(sub) -> None:
    p = sub.add_parser("methods", help="list the methods and what each needs")
    p.set_defaults(func=run_methods)


def run_methods(args) -> int:
    print("\n".join(needs_lines()))
    print(f"(an extra installs with {install_hint('EXTRA')}; 'features' are HOG rows, 'x' in a "
          "pair file)")
    return 0
