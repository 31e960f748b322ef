"""Network checkpoints: one ``torch.save`` of plain types (loadable with ``weights_only=True``).

Keys: ``format`` ("coid-dmgm", for every network), ``arch`` (dmgm, gcn-gm, dgmc, bdgm; absent in
DMGM checkpoints written before the baselines, which ``matchers.registry.arch_of`` reads as
dmgm), ``model`` (the arch's config dict: plane, edge attribute, threshold, ...),
``state_dict``, ``metrics``, ``code_version``; training checkpoints add ``optimizer``, ``epoch``,
``rng`` and ``history`` so a killed run resumes where it stopped. Which network class an arch
names is the registry's (``coid.matchers.registry``); this file only reads and writes.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import subprocess
from pathlib import Path

import torch

from coid.data.types import DataError

FORMAT = "coid-dmgm"


@functools.lru_cache(maxsize=1)  # asked once per process, not once per epoch
def code_version() -> str:
    """The coid version, plus the git commit (and '+dirty') when run from a checkout."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, text=True,
                             capture_output=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, text=True, capture_output=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha, dirty = "", ""
    return _version() + (f"+g{sha}" if sha else "") + (".dirty" if sha and dirty else "")


def _version() -> str:
    try:
        return importlib.metadata.version("coid")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree, not installed
        return "0+unknown"


def save_atomic(obj: dict, path: str | os.PathLike) -> None:
    """Write so that ``path`` is always either the old or the new complete file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such checkpoint")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same user error
        first = (str(e).strip().splitlines() or [""])[0]  # torch's own messages run long
        raise DataError(f"{path}: not a readable DMGM checkpoint ({type(e).__name__}: "
                        f"{first})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise DataError(f"{path}: not a DMGM checkpoint (format {ck.get('format')!r})"
                        if isinstance(ck, dict) else f"{path}: not a DMGM checkpoint")
    return ck
