"""The paper's baselines (GCN-GM, DGMC, BDGM): the B-spline kernel against hand-computed values,
training down on a tiny set, checkpoints, and the matchers behind the registry."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torch_geometric")

from tiny_pairs import tiny_pair  # noqa: E402

from coid.data.npz import load  # noqa: E402
from coid.eval.protocol import evaluate  # noqa: E402
from coid.graph import cartesian_pseudo  # noqa: E402
from coid.matchers.network import load_network  # noqa: E402
from coid.matchers.registry import build_network  # noqa: E402
from coid.models.checkpoint import load_checkpoint  # noqa: E402
from coid.models.common import collate, pair_item  # noqa: E402
from coid.models.spline import BSplineConv, SplineCNN, spline_basis, spline_weighting  # noqa: E402
from coid.train.export import export  # noqa: E402
from coid.train.loop import train  # noqa: E402

TINY = {"gcn-gm": {"hidden": 16, "dropout": 0.0},
        "dgmc": {"hidden": 16, "r": 8, "steps": 2, "dropout": 0.0},
        "bdgm": {"hidden": 16, "dropout": 0.1, "samples": 4}}


# --- the B-spline kernel --------------------------------------------------------------------
def test_basis_matches_hand_computed_values():
    # k = 3 knots a dimension, open: v = u (k - 1); u = (0.1, 0.7) -> v = (0.2, 1.4)
    basis, wi = spline_basis(torch.tensor([[0.1, 0.7]]), torch.tensor([3, 3]),
                             torch.tensor([1, 1], dtype=torch.uint8))
    # corners (0,0), (1,0), (0,1), (1,1) around knots (0, 1): weights of the hat functions
    np.testing.assert_allclose(basis[0].numpy(), [0.8 * 0.6, 0.2 * 0.6, 0.8 * 0.4, 0.2 * 0.4],
                               rtol=1e-6)
    # kernel index = knot_0 + 3 knot_1
    assert wi[0].tolist() == [0 + 3 * 1, 1 + 3 * 1, 0 + 3 * 2, 1 + 3 * 2]
    # u = 1 of an open spline sits on the last knot; the other corner wraps with weight 0
    basis, wi = spline_basis(torch.tensor([[1.0]]), torch.tensor([3]),
                             torch.tensor([1], dtype=torch.uint8))
    assert basis[0].tolist() == [1.0, 0.0] and wi[0].tolist() == [2, 0]
    # a closed spline has k intervals: v = u k
    basis, wi = spline_basis(torch.tensor([[0.9]]), torch.tensor([3]),
                             torch.tensor([0], dtype=torch.uint8))
    np.testing.assert_allclose(basis[0].numpy(), [0.3, 0.7], rtol=1e-5)
    assert wi[0].tolist() == [2, 0]


def test_conv_matches_hand_computed_values():
    # 3 nodes, 1-d features and pseudo-coordinates, k = 3: Θ = (1, 10, 100), root 2, bias 0.5
    conv = BSplineConv(1, 1, dim=1, kernel_size=3)
    with torch.no_grad():
        conv.weight.copy_(torch.tensor([1.0, 10.0, 100.0]).view(3, 1, 1))
        conv.lin.weight.fill_(2.0)
        conv.bias.fill_(0.5)
    x = torch.tensor([[1.0], [2.0], [3.0]])
    edge_index = torch.tensor([[1, 2, 0], [0, 0, 1]])  # 1 -> 0, 2 -> 0, 0 -> 1
    u = torch.tensor([[0.25], [1.0], [0.0]])
    out = conv(x, edge_index, u)[:, 0].tolist()
    # node 0: mean(2 (Θ0 + Θ1)/2, 3 Θ2) + 2·1 + 0.5; node 1: 1 Θ0 + 2·2 + 0.5; node 2: no
    # neighbours, root and bias only
    np.testing.assert_allclose(out, [(11.0 + 300.0) / 2 + 2.5, 1.0 + 4.5, 6.5], rtol=1e-6)


def test_state_dict_loads_into_pygs_spline_conv(monkeypatch):
    """PyG's SplineConv, its pyg-lib ops replaced by ours, takes our state dict unchanged and
    gives our output: same names, shapes, aggregation and root/bias convention."""
    import torch_geometric.nn.conv.spline_conv as pyg_spline

    monkeypatch.setattr(pyg_spline, "spline_basis", spline_basis)
    monkeypatch.setattr(pyg_spline, "spline_weighting", spline_weighting)
    torch.manual_seed(0)
    ours = BSplineConv(4, 3, dim=2, kernel_size=5)
    theirs = pyg_spline.SplineConv(4, 3, dim=2, kernel_size=5)
    assert {k: v.shape for k, v in ours.state_dict().items()} == \
        {k: v.shape for k, v in theirs.state_dict().items()}
    theirs.load_state_dict(ours.state_dict())
    x = torch.randn(6, 4)
    ei = torch.tensor([[0, 1, 2, 3, 4, 5, 0, 2], [1, 0, 3, 2, 5, 4, 5, 1]])
    u = torch.rand(ei.shape[1], 2)
    with pytest.warns(UserWarning):  # PyG's note about its CPU kernels
        ref = theirs(x, ei, u)
    torch.testing.assert_close(ours(x, ei, u), ref)


def test_cartesian_pseudo_coordinates():
    pts = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 2.0]])
    ei = np.array([[0, 1, 0, 2], [1, 0, 2, 0]])
    u = cartesian_pseudo(pts, ei)
    # v_i - v_j over 2 max|.| = 8, then + 1/2
    np.testing.assert_allclose(u, [[0.0, 0.5], [1.0, 0.5], [0.5, 0.25], [0.5, 0.75]])


def test_spline_cnn_cat_width():
    net = SplineCNN(5, 4, dim=2, layers=2, cat=True)
    assert net.final.in_features == 5 + 2 * 4


# --- the networks ---------------------------------------------------------------------------
def config(arch, data, out, **over):
    cfg = {"arch": arch, "data": str(data), "train_runs": "001", "dev_runs": "", "epochs": 3,
           "batch_size": 4, "lr": 1e-2, "loss": "nll", "out": str(out), "threads": 1,
           "progress": False, "tensorboard": False, "model": dict(TINY[arch])}
    cfg.update(over)
    return cfg


@pytest.mark.parametrize("arch", list(TINY))
def test_trains_down_on_a_tiny_set(arch, tiny_npz, tmp_path):
    out = tmp_path / arch
    hist = train(config(arch, tiny_npz, out, epochs=60))["history"]
    assert hist[-1]["loss"] < 0.2 * hist[0]["loss"], (hist[0], hist[-1])
    export(out / "last.pt", tmp_path / f"{arch}.pt", show=False)
    from coid.matchers.registry import get_matcher

    m = get_matcher(arch, checkpoint=tmp_path / f"{arch}.pt")
    summary = evaluate(m, load(tiny_npz).select("001"), threshold=m.threshold, n_boot=0,
                       show=False).summary
    assert summary["f1"] >= 0.9, summary


@pytest.mark.parametrize("arch", list(TINY))
def test_padding_never_changes_a_pairs_result(arch):
    torch.manual_seed(0)
    net = build_network(arch, TINY[arch]).eval()
    small = tiny_pair(2, n_common=3, extra_a=0, extra_b=1)
    big = [tiny_pair(3, n_common=9, extra_a=4, extra_b=3), tiny_pair(4, n_common=6, extra_b=5)]

    def run(pairs):
        b = collate([pair_item(p, net.cfg) for p in pairs])
        with torch.no_grad():
            return net(b)["Y"][:, :len(small.a), :len(small.b)]

    alone, batched = run([small])[0], run([big[0], small, big[1]])[1]
    torch.testing.assert_close(batched, alone, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(alone.sum(1).numpy(), 1.0, rtol=1e-5)


def test_checkpoint_round_trip_and_arch_check(tiny_npz, tmp_path):
    from coid.data.types import DataError
    from coid.matchers.baselines import BdgmMatcher, DgmcMatcher

    train(config("dgmc", tiny_npz, tmp_path / "d", epochs=1))
    metrics = export(tmp_path / "d" / "last.pt", tmp_path / "d.pt", show=False)
    stored = load_checkpoint(tmp_path / "d.pt")
    assert stored["arch"] == "dgmc" and stored["model"]["tau"] == metrics["tau"]
    assert all(v.dtype == torch.float16 for v in stored["state_dict"].values()
               if v.is_floating_point())
    model, _ = load_network(tmp_path / "d.pt")
    for k, v in model.state_dict().items():
        ref = stored["state_dict"][k]
        assert torch.equal(v, ref.float() if ref.is_floating_point() else ref), k
    m = DgmcMatcher(checkpoint=tmp_path / "d.pt")
    assert m.threshold == metrics["tau"] and not m.needs_world
    with pytest.raises(DataError, match="dgmc checkpoint"):
        BdgmMatcher(checkpoint=tmp_path / "d.pt")


def test_bdgm_uncertainty_and_decision(tiny_npz, tmp_path):
    from coid.matchers.baselines import BdgmMatcher

    torch.manual_seed(0)
    m = BdgmMatcher(model=build_network("bdgm", {"hidden": 16, "dropout": 0.5, "samples": 6}))
    pair = tiny_pair(5)
    Y, U = m.prepare(pair)
    assert Y.shape == (len(pair.a), len(pair.b)) and U.shape == (len(pair.a),)
    assert np.all((U >= 0) & (U <= 1 + 1e-6))
    np.testing.assert_allclose(Y.sum(1), 1.0, rtol=1e-5)
    Y2, U2 = m.prepare(pair)  # fixed dropout masks: deterministic inference
    np.testing.assert_array_equal(Y, Y2)
    assert len(m.decide((Y, U), 1.0).pairs) == min(Y.shape)
    kept = m.decide((Y, U), float(np.median(U))).pairs[:, 0]
    assert set(kept) <= set(np.flatnonzero(U <= np.median(U) + 1e-9))
    assert len(m.decide((Y, U), -1.0).pairs) == 0


def test_registry_lists_the_baselines(tmp_path):
    from coid.matchers.registry import METHODS, available_methods, method_names
    from coid.matchers.registry import shipped_weights as packaged

    for name in ("gcn-gm", "dgmc", "bdgm"):
        assert METHODS[name].learned and name in method_names()
        assert (name in available_methods()) == packaged(name).exists()


def test_shipped_baselines_match_a_pair():
    from coid.matchers.registry import get_matcher
    from coid.matchers.registry import shipped_weights as packaged

    for name in ("gcn-gm", "dgmc", "bdgm"):
        if not packaged(name).exists():
            pytest.skip(f"no shipped checkpoint at {packaged(name)}")
        m = get_matcher(name)
        pair = tiny_pair(4)
        res = m.match(pair)
        assert res.scores.shape == (len(pair.a), len(pair.b))
        assert np.all((res.confidence >= 0) & (res.confidence <= 1 + 1e-6))
