"""Network architectures by name: the model class and the matcher that serves it.

A checkpoint records its ``arch`` (one written before there were several is DMGM's); the model
class's ``Config`` rebuilds it from the checkpoint's ``model`` dict.
"""

from __future__ import annotations

import importlib

from coid.data.types import DataError
from coid.models.checkpoint import load_checkpoint

# arch -> ("module:model class", "module:matcher class"); imported only when asked for
ARCHS: dict[str, tuple[str, str]] = {
    "dmgm": ("coid.models.dmgm:DMGM", "coid.models.dmgm_matcher:DmgmMatcher"),
    "gcn-gm": ("coid.models.gcn_gm:GcnGm", "coid.models.baseline_matchers:GcnGmMatcher"),
    "dgmc": ("coid.models.dgmc:DGMC", "coid.models.baseline_matchers:DgmcMatcher"),
    "bdgm": ("coid.models.bdgm:BDGM", "coid.models.baseline_matchers:BdgmMatcher"),
}
DEFAULT_ARCH = "dmgm"


def _get(target: str):
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def check_arch(arch: str) -> str:
    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)}")
    return arch


def model_class(arch: str):
    return _get(ARCHS[check_arch(arch)][0])


def matcher_class(arch: str):
    return _get(ARCHS[check_arch(arch)][1])


def build(arch: str, model_cfg: dict):
    """A fresh network of ``arch`` from a (partial) config dict."""
    cls = model_class(arch)
    return cls(cls.Config.from_dict(model_cfg))


def arch_of(ck: dict) -> str:
    return ck.get("arch", DEFAULT_ARCH)


def load_model(path, arch: str | None = None):
    """(model in eval mode, fp32, the checkpoint dict) of a checkpoint file; with ``arch``, a
    checkpoint of another architecture is refused."""
    ck = load_checkpoint(path)
    found = arch_of(ck)
    if arch is not None and found != arch:
        raise DataError(f"{path}: a {found} checkpoint, not {arch}")
    model = build(found, ck["model"])
    model.load_state_dict({k: v.float() if v.is_floating_point() else v
                           for k, v in ck["state_dict"].items()})
    return model.eval(), ck
