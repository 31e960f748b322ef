"""The optional extras, and the one line that names the fix when one is missing.

coid's core installs with numpy and scipy only; what needs more comes in an extra of
``pyproject.toml`` (and the networks' weights in the ``coid-models`` distribution, ``models/``).
The distribution is ``coid-perception``: ``coid`` on PyPI is an unrelated package.
"""

from __future__ import annotations

# the top-level module a failed import names -> the extra that installs it
EXTRA_OF_MODULE = {
    "torch": "nn", "torch_geometric": "nn", "coid_models": "nn",
    "yaml": "train", "tensorboard": "train",
    "matplotlib": "plot",
    "sumolib": "sim", "libsumo": "sim", "open3d": "sim", "skimage": "sim", "traci": "sim",
    "pytest": "dev", "hypothesis": "dev", "jsonschema": "dev",
    "pygmtools": "gm", "ray": "cluster", "threadpoolctl": "cluster", "pypcd4": "v2x",
    "onnx": "deploy", "onnxruntime": "deploy", "onnxscript": "deploy",
}


# a command's own extra, named instead where it holds the missing one (train holds nn)
COMMAND_EXTRA = {"train": ("train", {"nn", "train"}), "simulate": ("sim", {"sim", "plot"})}


def install_hint(extra: str) -> str:
    """How to install an extra: in a checkout, through the setup script or pip (the networks'
    weights, for nn and train, are the coid-models distribution in models/)."""
    models = "-e ./models " if extra in ("nn", "train") else ""
    return f"bash scripts/setup.sh {extra}, or pip install {models}-e '.[{extra}]' in a checkout"


def extra_for(module: str | None) -> str | None:
    """The extra that provides ``module`` (a dotted name's top level), or None."""
    return EXTRA_OF_MODULE.get((module or "").partition(".")[0])


def missing_extra_message(err: ImportError, command: str) -> str | None:
    """One line naming the missing module, its extra and the fix, for ``coid COMMAND``; None
    where the module belongs to no extra (a real bug, to be shown as it is)."""
    extra = extra_for(err.name)
    if extra is None:
        return None
    own, holds = COMMAND_EXTRA.get(command, (extra, set()))
    if extra in holds:
        extra = own
    return (f"coid {command} needs the '{extra}' extra (no module {err.name!r}): "
            f"{install_hint(extra)}")
