"""The one registry: method name -> matcher class, network class, shipped weights.

Learned methods are named as ``"module:Class"`` strings so that torch is imported only when a
network is asked for. A network's architecture name (``arch``, recorded in its checkpoints) is the
name of the method it was written for: ``dmgm``, ``gcn-gm``, ``dgmc``, ``bdgm``.
"""

from __future__ import annotations

import importlib
import importlib.resources
from dataclasses import dataclass
from pathlib import Path

from coid.data.extras import install_hint
from coid.data.types import DataError
from coid.matchers.base import Matcher
from coid.matchers.boxreg import BoxRegNoPriorMatcher
from coid.matchers.cbm import CbmMatcher, CbmNoPriorMatcher
from coid.matchers.geometric import (
    GeometricNoGnssMatcher,
    GnssConsensusMatcher,
    GnssMatcher,
    HogMatcher,
)

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"  # coid's own: *.npz, cards
MODELS_PACKAGE = "coid_models"  # the networks' weights: distribution coid-models (models/)
# a source checkout run without installing coid-models (PYTHONPATH=src) finds them here
CHECKOUT_MODELS = Path(__file__).resolve().parents[3] / "models" / MODELS_PACKAGE


@dataclass(frozen=True)
class Method:
    matcher: type | str  # the class, or "module:Class" where it needs torch or an extra
    network: str | None = None  # "module:Class" of the nn.Module, for networks
    weights: str | None = None  # file name of the shipped weights (see shipped_weights)
    # coid*: the weights for input without appearance features (their MLP reads none)
    geometry_weights: str | None = None
    extra: str | None = None  # the optional extra its imports need, where not 'nn'

    @property
    def learned(self) -> bool:
        return self.weights is not None


METHODS: dict[str, Method] = {
    "gnss": Method(GnssMatcher),
    "hog": Method(HogMatcher),
    "gnss-consensus": Method(GnssConsensusMatcher),
    "geometric-nognss": Method(GeometricNoGnssMatcher),
    # the field's peers (checkpoints/peers.md): CBM, prior-free box registration, pygmtools
    "cbm": Method(CbmMatcher),
    "cbm-noprior": Method(CbmNoPriorMatcher),
    "boxreg-noprior": Method(BoxRegNoPriorMatcher),
    "gm-rrwm": Method("coid.matchers.gm:GmMatcher", extra="gm"),
    "gm-ipfp": Method("coid.matchers.gm:GmIpfpMatcher", extra="gm"),
    "gm-sm": Method("coid.matchers.gm:GmSmMatcher", extra="gm"),
    "gm-sinkhorn": Method("coid.matchers.gm:GmSinkhornMatcher", extra="gm"),
    "coid": Method("coid.matchers.coid:CoidMatcher", weights="coid.npz",
                   geometry_weights="coid-noapp.npz"),
    "coid-track": Method("coid.matchers.track:CoidTrackMatcher", weights="coid.npz",
                         geometry_weights="coid-noapp.npz"),
    "coid-nognss": Method("coid.matchers.coid:CoidNoGnssMatcher", weights="coid.npz",
                          geometry_weights="coid-noapp.npz"),
    "coid-nognss-track": Method("coid.matchers.coid:CoidNoGnssTrackMatcher", weights="coid.npz",
                                geometry_weights="coid-noapp.npz"),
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


def shipped_weights(name: str, appearance: bool = True) -> Path:
    """The path of the weights shipped for method ``name`` (it may not be installed): coid's
    own in ``coid/checkpoints/``, a network's in the ``coid_models`` package. ``appearance``
    False: the weights for input without appearance features (coid*)."""
    m = method(name)
    weights = m.weights if appearance else m.geometry_weights
    if weights is None:
        raise DataError(f"method {name!r} is learning-free: it has no weights" if appearance
                        else f"method {name!r} has no weights for input without features")
    if m.network is None:
        return CHECKPOINTS / weights
    try:
        return Path(str(importlib.resources.files(MODELS_PACKAGE).joinpath(weights)))
    except ModuleNotFoundError:
        return CHECKOUT_MODELS / weights


def installed_weights(name: str) -> Path:
    """``shipped_weights(name)``, refused in one line naming the fix where not installed."""
    path = shipped_weights(name)
    if not path.exists():
        raise DataError(f"method '{name}' needs its weights {path.name} from the coid-models "
                        f"distribution (the 'nn' extra's): {install_hint('nn')}")
    return path


def needs(name: str) -> dict:
    """What method ``name`` needs of its input and install: ``inputs`` (required observation
    keys), ``optional`` (read where present), ``extra`` (None for the core install)."""
    m = method(name)
    extra = m.extra or ("nn" if m.network else None)
    try:
        cls = resolve(m.matcher)
    except ImportError:
        cls = None
    inputs, optional = ["pos"], []
    if cls is not None:
        if cls.uses_labels:
            optional.append("label")
        if cls.needs_world:
            inputs.append("pos_world")
        (inputs if cls.needs_features else optional if cls.uses_features else []).append(
            "features")
    return {"inputs": inputs, "optional": optional, "extra": extra, "known": cls is not None}


def available_methods() -> list[str]:
    """The methods whose dependencies (and, for learned ones, weights) are installed."""
    return [name for name in METHODS if not missing(name)]


def missing(name: str) -> str | None:
    """What method ``name`` lacks here (an extra, its weights), or None where it runs."""
    m = method(name)
    try:
        resolve(m.matcher)
    except ImportError as e:
        return f"the '{m.extra}' extra" if m.extra else f"{e.name or 'a dependency'}"
    if m.learned and not shipped_weights(name).exists():
        return f"its weights {m.weights}"
    return None


def unavailable_note() -> str | None:
    """One line naming the methods ``available_methods`` leaves out and the extra they need,
    or None where every method is available."""
    by_extra: dict[str, list[str]] = {}
    for name, m in METHODS.items():
        if missing(name):
            by_extra.setdefault(m.extra or "nn", []).append(name)
    if not by_extra:
        return None
    need = {"nn": "the 'nn' extra and the networks' weights"}
    return "not run: " + "; ".join(
        f"{', '.join(names)} (they need {need.get(extra, f'the {extra!r} extra')}: "
        f"{install_hint(extra)})" for extra, names in by_extra.items())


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
