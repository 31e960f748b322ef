"""Input without appearance features: coid* on their geometry-only weights, pair files without
``x``, and the one-line refusal of the methods that need features."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import coid
from coid.data.npz import PairSet, from_pairs, load, save
from coid.data.types import DataError
from coid.eval.protocol import evaluate
from coid.matchers import get_matcher
from coid.matchers.registry import METHODS, needs, shipped_weights
from coid.matchers.scorer import APPEARANCE, FEATURES, PairScorer
from conftest import make_pair

COID = ("coid", "coid-nognss", "coid-nognss-track")


def without_features(pair, side="ab"):
    def strip(o):
        return dataclasses.replace(o, features=np.zeros((len(o), 0), np.float16))

    return dataclasses.replace(pair, a=strip(pair.a) if "a" in side else pair.a,
                               b=strip(pair.b) if "b" in side else pair.b)


def as_dict(obs, features=True):
    d = {"pos": obs.pos.tolist(), "pos_world": obs.pos_world.tolist(),
         "label": obs.label.tolist()}
    if features:
        d["features"] = obs.features.astype(float).tolist()
    return d


def test_the_geometry_only_weights_have_no_appearance_input():
    for variant in ("gnss", "nognss"):
        s = PairScorer(variant, shipped_weights("coid", appearance=False))
        assert not set(s.features) & set(APPEARANCE) and s.embedding is None
        assert s.layers[0][0].shape[0] == len(FEATURES) - len(APPEARANCE) == len(s.mu)
        full = PairScorer(variant, shipped_weights("coid"))
        assert full.features == FEATURES and full.uses_appearance


@pytest.mark.parametrize("method", COID)
@pytest.mark.parametrize("side", ["a", "b", "ab"])
def test_coid_without_features_on_either_side_uses_the_geometry_only_weights(method, side):
    pair = make_pair(seed=3, offset=(1.0, -0.5), noise=0.1)
    m = get_matcher(method)
    bare = without_features(pair, side)
    assert m.scorer_for(bare).path.name == "coid-noapp.npz"
    assert m.scorer_for(pair).path.name == "coid.npz"
    got = m.match(bare)
    truth = {tuple(p) for p in pair.ground_truth().tolist()}
    assert len({tuple(p) for p in got.pairs.tolist()} & truth) >= len(truth) - 1
    # the geometry-only scorer reads no appearance: the same answer with the features present
    geo = get_matcher(method, checkpoint=str(shipped_weights(method, appearance=False)))
    with_f = geo.match(pair)
    np.testing.assert_array_equal(with_f.pairs, got.pairs)
    np.testing.assert_allclose(with_f.scores, got.scores)


def test_match_without_features_reports_the_threshold_it_used():
    pair = make_pair(seed=1)
    geo = PairScorer("gnss", shipped_weights("coid", appearance=False))
    out = coid.match(as_dict(pair.a, False), as_dict(pair.b, False), method="coid")
    assert out["threshold"] == pytest.approx(geo.p_min) and out["matches"]
    out = coid.match(as_dict(pair.a), as_dict(pair.b), method="coid")
    assert out["threshold"] == pytest.approx(PairScorer("gnss", shipped_weights("coid")).p_min)
    out = coid.match(as_dict(pair.a, False), as_dict(pair.b, False), method="coid",
                     threshold=0.9)
    assert out["threshold"] == 0.9


def test_a_threshold_set_after_construction_holds_for_input_without_features():
    pair = without_features(make_pair(seed=1))
    m = get_matcher("coid")
    assert m.threshold_for(pair) != m.threshold
    m.threshold = 0.9  # as the engine sets a calibrated one
    assert m.threshold_for(pair) == 0.9


def test_an_appearance_checkpoint_on_input_without_features_is_refused_in_one_line():
    pair = without_features(make_pair(seed=2))
    m = get_matcher("coid", checkpoint=str(shipped_weights("coid")))
    with pytest.raises(DataError, match="drop-feature s_app --drop-feature hog_cos"):
        m.match(pair)


@pytest.mark.parametrize("x", ["absent", "empty"])
def test_pair_files_without_features_serve_every_method_that_needs_none(tmp_path, x):
    pairs = [make_pair(seed=s, noise=0.1) for s in range(4)]
    for k, p in enumerate(pairs):
        p.run = f"{k % 2:03d}"
    arrays = from_pairs(pairs)
    if x == "absent":
        del arrays["x"]
    else:
        arrays["x"] = arrays["x"][:, :0]
    path = tmp_path / "geo.npz"
    save(path, arrays)
    data = load(path)
    assert next(data.pairs()).a.features.shape[1] == 0
    for name in ("gnss", "gnss-consensus", "geometric-nognss", *COID):
        f1 = evaluate(get_matcher(name), data.select("001"), data.select("000"), show=False,
                      n_boot=0).summary["f1"]
        assert f1 > 0.5, name
    stored = evaluate(get_matcher("coid-nognss"), data, show=False, n_boot=0).summary
    assert stored["threshold"] == PairScorer("nognss", shipped_weights("coid", False)).p_min
    for name in ("hog", "dmgm", "gcn-gm"):
        if name != "hog" and not _has_torch():
            continue
        with pytest.raises(DataError, match="needs appearance features"):
            evaluate(get_matcher(name), data, show=False, n_boot=0)


def test_the_command_line_refuses_hog_on_a_file_without_features_in_one_line(tmp_path):
    arrays = from_pairs([make_pair(seed=0)])
    del arrays["x"]
    save(tmp_path / "geo.npz", arrays)
    r = subprocess.run([sys.executable, "-m", "coid.cli", "evaluate", str(tmp_path / "geo.npz"),
                        "--method", "hog", "--json"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "needs appearance features" in r.stderr


def test_coid_methods_lists_every_method_with_what_it_needs():
    r = subprocess.run([sys.executable, "-m", "coid.cli", "methods"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    lines = {ln.split()[0]: ln for ln in r.stdout.splitlines() if ln and ln[0] != "("}
    assert set(lines) == set(METHODS)
    assert "features" in lines["hog"] and "pos_world" in lines["gnss"]
    assert "features where given" in lines["coid"] and "'nn' extra" in lines["dmgm"]
    assert needs("geometric-nognss")["inputs"] == ["pos"]
    r = subprocess.run([sys.executable, "-m", "coid.cli", "evaluate", "-h"],
                       capture_output=True, text=True)
    flat = "".join(r.stdout.split())  # argparse wraps the list, also at hyphens
    assert all(name in flat for name in METHODS), flat


def test_fit_coid_without_appearance_writes_weights_with_no_appearance_input(tiny_npz, tmp_path):
    pytest.importorskip("torch")
    from coid.train.coid_fit import fit

    out = tmp_path / "noapp.npz"
    data = PairSet({k: v for k, v in np.load(tiny_npz).items() if k != "x"}, "tiny-no-x")
    fit(data, str(out), show=False, drop=APPEARANCE)
    with np.load(out) as z:
        assert "emb_w" not in z.files
        assert list(z["nognss_features"]) == [f for f in FEATURES if f not in APPEARANCE]
    with pytest.raises(DataError, match="--drop-feature s_app"):
        fit(data, str(tmp_path / "full.npz"), show=False)
    m = get_matcher("coid-nognss", checkpoint=str(out))
    assert m.match(next(data.pairs())).pairs.shape[1] == 2
    json.loads(PairScorer("gnss", out).meta)


def _has_torch() -> bool:
    try:
        import torch_geometric  # noqa: F401
    except ImportError:
        return False
    return True
