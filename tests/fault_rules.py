"""The rule of the fault-injection tests: a refused input gives no traceback, exit status 2 and
one line on standard error (warnings aside) that names the problem."""

from __future__ import annotations

import json

from coid.cli import main


def refused(capsys, *argv, match: str | None = None) -> str:
    """Run ``coid ARGV``; assert it is refused by the rule above; the error line."""
    capsys.readouterr()
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's own errors exit from inside parse_args
        code = e.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and ": warning:" not in ln]
    assert code == 2, f"exit {code} for {argv}: {err}"
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("coid"), err
    if match is not None:
        assert match in lines[0], lines[0]
    return lines[0]


def strict_json(text: str):
    """json.loads that refuses NaN and Infinity, which are not JSON."""
    def no(c):
        raise AssertionError(f"not JSON: {c}")
    return json.loads(text, parse_constant=no)
