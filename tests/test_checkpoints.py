"""Every shipped network checkpoint gives the outputs it gave when the fixture was written
(``tests/scripts/checkpoint_outputs.py``): a config key added since must default, for an old
checkpoint, to the behaviour it was trained with."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parent / "scripts"))

from checkpoint_outputs import outputs  # noqa: E402

from coid.matchers.registry import METHODS, shipped_weights  # noqa: E402

FIXTURE = np.load(Path(__file__).resolve().parent / "fixtures" / "checkpoint_outputs.npz")
NETWORKS = [n for n, m in METHODS.items() if m.network]


@pytest.mark.parametrize("name", NETWORKS)
def test_shipped_checkpoint_outputs_unchanged(name):
    if not shipped_weights(name).exists():
        pytest.skip(f"{shipped_weights(name)} is not installed")
    got = outputs(name)
    want = [FIXTURE[k] for k in sorted((k for k in FIXTURE.files if k.startswith(name + "/")),
                                       key=lambda k: int(k.split("/")[1]))]
    assert len(got) == len(want)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-6)
