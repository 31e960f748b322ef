"""The one registry: method name -> matcher class, network class, shipped weights.

Learned methods are named as ``"module:Class"`` strings so that torch is imported only when a
network is asked for. A network's architecture name (``arch``, recorded in its checkpoints) is the
name of the method it was written for: ``dmgm``, ``gcn-gm``, ``dgmc``, ``bdgm``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from coid.data.types import DataError
from coid.matchers.base import Matcher
from coid.matchers.geometric import (
    GeometricNoGnssMatcher,
    GnssConsensusMatcher,
    GnssMatcher,
    HogMatcher,
)

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"


@dataclass(frozen=True)
class Method:
    matcher: type | str  # the class, or "module:Class" where it needs torch
    network: str | None = None  # "module:Class" of the nn.Module, for networks
    weights: str | None = None  # file name of the shipped weights in coid/checkpoints/

    @property
    def learned(self) -> bool:
        return self.weights is not None


METHODS: dict[str, Method] = {
    "gnss": Method(GnssMatcher),
    "hog": Method(HogMatcher),
    "gnss-consensus": Method(GnssConsensusMatcher),
    "geometric-nognss": Method(GeometricNoGnssMatcher),
    "coid": Method("coid.matchers.coid:CoidMatcher", weights="coid.npz"),
    "coid-nognss": Method("coid.matchers.coid:CoidNoGnssMatcher", weights="coid.npz"),
    "coid-nognss-track": Method("coid.matchers.coid:CoidNoGnssTrackMatcher", weights="coid.npz"),
    "dmgm": Method("coid.matchers.dmgm:DmgmMatcher", "coid.models.dmgm:DMGM", "dmgm.pt"),
    "dmgm-nognss": Method("coid.matchers.dmgm:DmgmNoGnssMatcher", "coid.models.dmgm:DMGM",
                          "dmgm-nognss.pt"),
    # the paper's baselines (no GNSS): spline GNN + SoftMax, + consensus, + MC-dropout uncertainty
    "gcn-gm": Method("coid.matchers.baselines:GcnGmMatcher", "coid.models.gcn_gm:GcnGm",
                     "gcn-gm.pt"),
    "dgmc": Method("coid.matchers.baselines:DgmcMatcher", "coid.models.dgmc:DGMC", "dgmc.pt"),
    "bdgm": Method("coid.matchers.baselines:BdgmMatcher", "coid.models.bdgm:BDGM", "bdgm.pt"),
}
ARCHS = tuple(n for n, m in METHODS.items() if m.network and not n.endswith("-nognss"))
DEFAULT_ARCH = "dmgm"  # checkpoints written before there were several architectures


def resolve(target: type | str):
    """The object a ``"module:attribute"`` target names (a class passes through)."""
    if not isinstance(target, str):
        return target
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def method_names() -> list[str]:
    return list(METHODS)


def method(name: str) -> Method:
    if name not in METHODS:
        raise DataError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return METHODS[name]


def shipped_weights(name: str) -> Path:
    """The path of the weights shipped for method ``name`` (it may not be installed)."""
    weights = method(name).weights
    if weights is None:
        raise DataError(f"method {name!r} is learning-free: it has no weights")
    return CHECKPOINTS / weights


def available_methods() -> list[str]:
    """The learning-free methods, and the learned ones whose dependencies and weights exist."""
    names = []
    for name, m in METHODS.items():
        if m.learned:
            try:
                resolve(m.matcher)
            except ImportError:
                continue
            if not shipped_weights(name).exists():
                continue
        names.append(name)
    return names


def get_matcher(name: str, **kwargs) -> Matcher:
    """A matcher of method ``name``; ``kwargs`` are its threshold, ``checkpoint`` (learned
    methods) and options (``DEFAULTS``), each checked."""
    m = method(name)
    if "checkpoint" in kwargs and not m.learned:
        raise DataError(f"method '{name}' is learning-free: it takes no checkpoint")
    return resolve(m.matcher)(**kwargs)


# -- networks by architecture --------------------------------------------------------------
def check_arch(arch: str) -> str:
    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)}")
    return arch


def network_class(arch: str):
    """The nn.Module class of architecture ``arch``."""
    return resolve(METHODS[check_arch(arch)].network)


def arch_matcher_class(arch: str) -> type[Matcher]:
    """The matcher that serves a network of ``arch``."""
    return resolve(METHODS[check_arch(arch)].matcher)


def build_network(arch: str, model_cfg: dict, stored: bool = False):
    """A fresh network of ``arch`` from a (partial) config dict; ``stored``: a checkpoint's, whose
    missing keys take the values it was trained with."""
    cls = network_class(arch)
    return cls((cls.Config.from_checkpoint if stored else cls.Config.from_dict)(model_cfg))


def arch_of(ck: dict) -> str:
    return ck.get("arch", DEFAULT_ARCH)
