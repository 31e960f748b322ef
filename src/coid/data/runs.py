"""Run-id selections such as ``069-083`` or ``069,071,080-083``.

A run is one simulated episode; its frames are consecutive and correlated, so data is only ever
split by whole runs.
"""

from __future__ import annotations

from collections.abc import Iterable

from coid.data.types import DataError


def parse_runs(spec: str) -> list[tuple[str, str]]:
    """Parse a spec into inclusive (first, last) items; a single run is (r, r)."""
    items = []
    for part in spec.replace(" ", "").split(","):
        if not part:
            continue
        first, sep, last = part.partition("-")
        if not first or (sep and not last):
            raise DataError(f"run spec {spec!r}: cannot read {part!r} (use e.g. 069-083,085)")
        items.append((first, last or first))
    if not items:
        raise DataError(f"run spec {spec!r} names no run")
    return items


def run_in(run: str, items: list[tuple[str, str]]) -> bool:
    for first, last in items:
        if first.isdigit() and last.isdigit() and run.isdigit():
            if int(first) <= int(run) <= int(last):
                return True
        elif first <= run <= last:
            return True
    return False


def select_runs(runs: Iterable[str], spec: str | None) -> set[str]:
    """The runs among ``runs`` that ``spec`` names (all of them when spec is None)."""
    runs = set(runs)
    if spec is None:
        return runs
    items = parse_runs(spec)
    return {r for r in runs if run_in(r, items)}
