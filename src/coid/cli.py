"""The ``coid`` command line: it only wires each layer's subcommands.

Every subcommand lives beside the code it runs and owns its ``add_parser`` and its run
function. Every data or option problem, and a missing optional extra (torch, matplotlib, SUMO,
PyYAML, ...), is one line on standard error naming the problem and the fix, exit status 2.
Progress bars go to standard error so that ``--json`` output stays clean.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from coid.data.extras import missing_extra_message
from coid.data.types import DataError

# (module, in the order the help lists them); each module is imported only to build its parser,
# and what its commands need (torch, matplotlib, SUMO) only when one is chosen
COMMANDS = ("coid.data.cli",  # info, import-dmgm
            "coid.eval.cli",  # evaluate, table, pose-errors, report, view
            "coid.train.cli",  # train, fit-coid
            "coid.sim.cli",  # simulate
            "coid.demo",  # demo
            "coid.bench",  # bench
            "coid.api",  # match
            "coid.matchers.cli",  # methods
            "coid.matchers.onnx_cli")  # export-onnx


# modules a command imports only once under way (after its progress bar, or in workers):
# imported first, so that a missing extra is one line and nothing before it
PREFLIGHT = {"simulate": ("sumolib", "libsumo")}


class OneLineParser(argparse.ArgumentParser):
    """argparse's errors in one line, as every other error (the usage is in --help)."""

    def error(self, message):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="coid", description="Correspondence identification "
                                 "between two connected vehicles' observations.")
    sub = ap.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(name).add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _log_to_stderr()
    try:
        for module in PREFLIGHT.get(args.command, ()):
            importlib.import_module(module)
        code = args.func(args)
    except DataError as e:
        print(f"coid: error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        line = missing_extra_message(e, args.command)
        if line is None:
            raise
        print(f"coid: error: {line}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        return 130
    return int(code or 0)


def _log_to_stderr() -> None:
    """The library logs to the ``coid`` logger (an embedding application routes or silences
    it); the command prints its warnings on standard error, one line each."""
    import logging

    class Stderr(logging.Handler):  # today's sys.stderr, not the one at first use
        def emit(self, record):
            print(f"coid: {record.getMessage()}", file=sys.stderr)

    log = logging.getLogger("coid")
    if not any(type(h).__name__ == "Stderr" for h in log.handlers):
        log.addHandler(Stderr())
        log.setLevel(logging.INFO)
        log.propagate = False


if __name__ == "__main__":
    sys.exit(main())
