"""Every installed network gives, within 1e-4, the Y it gave when the reference fixture was
written (``scripts/write_reference_outputs.py``): 30 synthetic pairs of 3, 9 and 20 objects. A
speed-up of the inference path must not change the numbers."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("write_reference_outputs",
                                               ROOT / "scripts" / "write_reference_outputs.py")
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)

FIXTURE = np.load(ref.FIXTURE)
NAMES = sorted({k.split("/")[0] for k in FIXTURE.files})
PAIRS = ref.reference_pairs()


def stored(name: str) -> list[np.ndarray]:
    keys = sorted((k for k in FIXTURE.files if k.startswith(name + "/")),
                  key=lambda k: int(k.split("/")[1]))
    return [FIXTURE[k] for k in keys]


def test_fixture_covers_every_installed_network():
    assert set(ref.installed_networks()) <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_reference_outputs_unchanged(name):
    from coid.matchers.registry import shipped_weights

    if not shipped_weights(name).exists():
        pytest.skip(f"{shipped_weights(name)} is not installed")
    got, want = ref.network_outputs(name, PAIRS), stored(name)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-4)


def test_pair_sizes():
    assert sorted({len(p.a) for p in PAIRS}) == [3, 9, 20]
    assert any(len(p.a) != len(p.b) for p in PAIRS)
