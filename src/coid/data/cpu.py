"""The CPU this runs on, as ``lscpu`` shows it: read once, for every benchmark and for choosing
bf16 where the CPU has AMX."""

from __future__ import annotations

from functools import cache


@cache
def cpu_model_and_flags() -> tuple[str, frozenset[str]]:
    """The CPU's model name and feature flags (Linux's /proc/cpuinfo; unknown and empty
    elsewhere)."""
    model, flags = "unknown CPU", frozenset()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model == "unknown CPU":
                    model = value.strip()
                elif key.strip() == "flags":
                    flags = frozenset(value.split())
                    break
    except OSError:
        pass
    return model, flags


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags."""
    return cpu_model_and_flags()[1]
