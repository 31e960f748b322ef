"""The one progress bar style of every long loop: on standard error, so ``--json`` stays clean,
and off for short loops."""

from __future__ import annotations

from tqdm import tqdm


def progress(it, total: int, desc: str, enabled: bool = True):
    return tqdm(it, total=total, desc=desc, leave=False, disable=not enabled or total < 200,
                mininterval=0.5, dynamic_ncols=True)
