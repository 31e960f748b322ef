"""The one progress bar style of every long loop: on standard error, so ``--json`` stays clean,
and off for short loops."""

from __future__ import annotations

import os

from tqdm import tqdm


def disabled_by_env() -> bool:
    """tqdm's own ``TQDM_DISABLE`` (any value but empty, 0 or false), which it honours only for
    bars that do not pass ``disable`` themselves."""
    return os.environ.get("TQDM_DISABLE", "").strip().lower() not in ("", "0", "false")


def progress(it, total: int, desc: str, enabled: bool = True):
    off = not enabled or total < 200 or disabled_by_env()
    return tqdm(it, total=total, desc=desc, leave=False, disable=off,
                mininterval=0.5, dynamic_ncols=True)
