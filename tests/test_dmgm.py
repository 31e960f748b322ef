"""DMGM network properties: equivariance, padding invariance, consensus at identity."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torch_geometric")

from tiny_pairs import TINY_MODEL, tiny_pair  # noqa: E402

from coid.data.types import Pair  # noqa: E402
from coid.matchers.dmgm import decide, row_std  # noqa: E402
from coid.models.common import collate, pair_item  # noqa: E402
from coid.models.dmgm import DMGM, DmgmConfig  # noqa: E402


def permuted(obs, perm):
    """The observation with its objects relabelled: new object k is old object perm[k]."""
    from dataclasses import replace

    return replace(obs, features=obs.features[perm], pos=obs.pos[perm],
                   pos_world=obs.pos_world[perm], label=obs.label[perm],
                   object_id=obs.object_id[perm])


def model(**over) -> DMGM:
    torch.manual_seed(0)
    cfg = DmgmConfig(**{**TINY_MODEL, "dropout": 0.5, "phi_dropout": 0.2, **over})
    return DMGM(cfg).eval()  # eval: dropout off, fixed indicators


def run(net, pairs):
    b = collate([pair_item(p, net.cfg) for p in pairs])
    with torch.no_grad():
        out = net(b)
    return {k: [v[i, :n, :m].numpy() for i, (n, m) in enumerate(b.sizes)] for k, v in out.items()}


def test_relabelling_permutes_s():
    net = model()
    pair = tiny_pair(1)
    pa = np.random.default_rng(0).permutation(len(pair.a))
    pb = np.random.default_rng(1).permutation(len(pair.b))
    base = run(net, [pair])
    rel_b = run(net, [Pair(pair.a, permuted(pair.b, pb))])
    rel_a = run(net, [Pair(permuted(pair.a, pa), pair.b)])
    # S = H H'ᵀ permutes with either graph's labels
    np.testing.assert_allclose(rel_b["S0"][0], base["S0"][0][:, pb], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(rel_a["S0"][0], base["S0"][0][pa], rtol=1e-4, atol=1e-4)
    # the indicators live on G, so relabelling G' permutes the whole output, consensus included
    np.testing.assert_allclose(rel_b["S"][0], base["S"][0][:, pb], rtol=1e-4, atol=1e-4)
    # relabelling G permutes the output exactly without consensus (U would be relabelled too)
    net0 = model(steps=0)
    b0, a0 = run(net0, [pair]), run(net0, [Pair(permuted(pair.a, pa), pair.b)])
    np.testing.assert_allclose(a0["Y"][0], b0["Y"][0][pa], rtol=1e-4, atol=1e-5)


def test_padding_never_changes_a_pairs_result():
    net = model()
    small = tiny_pair(2, n_common=3, extra_a=0, extra_b=1)
    big = [tiny_pair(3, n_common=9, extra_a=4, extra_b=3), tiny_pair(4, n_common=6, extra_b=5)]
    alone = run(net, [small])
    batched = run(net, [big[0], small, big[1]])
    for key in ("S0", "S", "Y"):
        np.testing.assert_allclose(batched[key][1], alone[key][0], rtol=1e-5, atol=1e-6)
    m1, m2 = decide(alone["Y"][0], 0.05), decide(batched["Y"][1], 0.05)
    np.testing.assert_array_equal(m1.pairs, m2.pairs)


def test_consensus_difference_is_zero_at_identity():
    net = model()
    pair = tiny_pair(5)
    same = Pair(pair.a, pair.a)
    b = collate([pair_item(same, net.cfg)])
    n = len(pair.a)
    with torch.no_grad():
        D = net.consensus_difference(torch.eye(n)[None], b)
    diag = D[0, torch.arange(n), torch.arange(n)]
    assert torch.allclose(diag, torch.zeros_like(diag), atol=1e-5)
    off = D[0][~torch.eye(n, dtype=torch.bool)]
    assert off.abs().max() > 1e-3  # and the difference is not trivially zero elsewhere


def test_softmax_rows_and_decision():
    net = model()
    Y = run(net, [tiny_pair(6)])["Y"][0]
    np.testing.assert_allclose(Y.sum(1), 1.0, rtol=1e-5)
    std = row_std(Y)
    np.testing.assert_allclose(std, Y.std(1))  # population std (ddof 0)
    m = decide(Y, float(np.median(std)))
    assert set(m.pairs[:, 0]) <= set(np.flatnonzero(std >= np.median(std)))
    assert len(set(m.pairs[:, 1])) == len(m.pairs)  # one-to-one
    np.testing.assert_allclose(m.confidence, Y[m.pairs[:, 0], m.pairs[:, 1]])
    assert len(decide(Y, 1.0).pairs) == 0


def test_gnss_switch_and_refusal():
    pair = tiny_pair(7)
    from dataclasses import replace

    no_world = Pair(replace(pair.a, pos_world=None), replace(pair.b, pos_world=None))
    net = model(gnss=False)
    assert run(net, [no_world])["Y"][0].shape == (len(pair.a), len(pair.b))
    with pytest.raises(ValueError, match="world positions"):
        run(model(gnss=True), [Pair(pair.a, pair.b), no_world])


AUTHORS = {"final_linear": True, "psi2_heads": 2, "plane": "xy"}


@pytest.mark.parametrize("over", [{}, AUTHORS], ids=["coid", "authors"])
def test_dense_attention_equals_pyg_message_passing(over):
    """The dense evaluation of the TransformerConv layers gives PyG's numbers and gradients."""
    pairs = [tiny_pair(s, n_common=3 + s, extra_a=s % 2, extra_b=1) for s in range(3)]
    sparse = model(dropout=0.0, phi_dropout=0.0, **over)
    sparse.dense = False
    dense = model(dropout=0.0, phi_dropout=0.0, **over)
    np.testing.assert_allclose(run(dense, pairs)["S"][2], run(sparse, pairs)["S"][2],
                               rtol=1e-4, atol=1e-5)
    # training mode: same loss and gradients (indicators seeded alike)
    from coid.models.common import loss_mse

    grads = []
    for net in (sparse, dense):
        net.train()
        torch.manual_seed(1)
        b = collate([pair_item(p, net.cfg) for p in pairs])
        net.zero_grad()
        loss_mse(net(b)["Y"], b).backward()
        grads.append(torch.cat([p.grad.flatten() for p in net.parameters()]))
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-3, atol=1e-6)


def test_authors_network_keys():
    """Each of the authors' differences is built where asked for, and only there."""
    plain, authors = model(), model(**AUTHORS, attn_dropout=0.5, psi2_dropout=0.5,
                                     phi_out_dropout=0.2)
    assert not hasattr(plain.psi, "final") and authors.psi.final.in_features == 8
    assert authors.psi2.convs[0].heads == 2 and plain.psi2.convs[0].heads == 1
    assert all(c.dropout == 0.5 for c in [*authors.psi.convs, *authors.psi2.convs])
    assert isinstance(authors.phi[-1], torch.nn.Dropout) and len(plain.phi) == 4
    # attention dropout acts in training only: eval outputs are deterministic
    pair = [tiny_pair(2)]
    np.testing.assert_array_equal(run(authors, pair)["Y"][0], run(authors, pair)["Y"][0])
    # in training, attention dropout alone changes the embeddings from draw to draw
    only_attn = model(attn_dropout=0.5, dropout=0.0).train()
    b = collate([pair_item(p, only_attn.cfg) for p in pair])
    h1, h2 = only_attn.embed(b)[0], only_attn.embed(b)[0]
    assert not torch.allclose(h1, h2)


def test_config_defaults_and_old_checkpoints():
    """DMGM() builds the trainable edge attribute; a stored config that lacks a key loads with
    the value it was trained with."""
    assert DmgmConfig().edge_attr == "dist_norm"
    old = {k: v for k, v in DmgmConfig().to_dict().items() if k != "edge_attr"}
    assert DmgmConfig.from_checkpoint(old).edge_attr == "sqdist"
    assert DmgmConfig.from_checkpoint({**old, "edge_attr": "dist_norm"}).edge_attr == "dist_norm"
    assert DmgmConfig.from_checkpoint(old).final_linear is False


@pytest.mark.parametrize("over", [{}, AUTHORS], ids=["coid", "authors"])
def test_padded_inference_equals_forward_and_follows_weight_updates(over):
    """``DMGM.infer`` (Ψ₂'s first projections from the indicator table, φ folded into Ψ₂'s
    final Linear, cached) gives ``forward``'s Y on a padded batch of unequal pairs, and still
    does after the weights change in place, as in training's dev checks."""
    from coid.models.padded import padded_pairs

    net = model(**over)
    pairs = [tiny_pair(5, n_common=3, extra_a=0, extra_b=2),
             tiny_pair(6, n_common=7, extra_a=3, extra_b=1), tiny_pair(7, n_common=5)]
    items = [pair_item(p, net.cfg) for p in pairs]

    def both():
        with torch.inference_mode():
            Y = net.infer(padded_pairs(items))
        return [Y[i, :n, :m].numpy() for i, (n, m) in enumerate(padded_pairs(items).sizes)], \
            run(net, pairs)["Y"]

    for _ in range(2):
        got, want = both()
        for g, w in zip(got, want):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-5)
        with torch.no_grad():  # an optimiser's step: every cached source changes in place
            for p in net.parameters():
                p.mul_(1.5)
    assert not np.allclose(got[1], both()[0][1], atol=1e-4)  # the update reached the output


def test_int8_precision_is_opt_in_and_close_to_fp32():
    """``precision=int8`` (the attention layers' weights in int8) moves Y a little, never the
    default; bf16 is torch's only."""
    from coid.matchers.base import OptionError
    from coid.matchers.dmgm import DmgmMatcher
    from coid.models.padded import int8_available

    if not int8_available():
        pytest.skip("this torch has no quantized ops")
    net = model(**AUTHORS)
    pairs = [tiny_pair(8, n_common=6, extra_a=2, extra_b=1), tiny_pair(9, n_common=4)]
    fp32 = DmgmMatcher(model=net)
    int8 = fp32.with_options(precision="int8")
    assert fp32.options["precision"] == "fp32"
    for a, b in zip(fp32.prepare_many(pairs), int8.prepare_many(pairs)):
        assert a.Y.shape == b.Y.shape
        assert 0 < np.abs(a.Y - b.Y).max() < 0.05
    with pytest.raises(OptionError, match="precision=bf16 is torch's"):
        fp32.with_options(precision="bf16", runtime="onnx")


def test_bf16_weights_are_cast_once_and_leave_fp32_alone():
    """``precision=bf16`` runs the products with weights from bf16 copies made once: Y stays near
    fp32's, a second call reuses the copies, new weights are cast afresh, and fp32 run after it,
    or under an autocast block after an fp32 call, gives what it gave before (the consensus
    table kept from one precision served the other and crashed)."""
    import torch

    from coid.matchers.dmgm import DmgmMatcher
    from coid.models.padded import infer_pairs, padded_batch

    net = model(**AUTHORS)
    pairs = [tiny_pair(8, n_common=6, extra_a=2, extra_b=1), tiny_pair(9, n_common=4)]
    fp32 = DmgmMatcher(model=net)
    bf16 = fp32.with_options(precision="bf16")
    before = [p.Y for p in fp32.prepare_many(pairs)]
    low = [p.Y for p in bf16.prepare_many(pairs)]
    for a, b in zip(before, low):
        assert 0 < np.abs(a - b).max() < 0.05
    conv = net.psi.convs[0]
    copies = {k: v[1] for k, v in conv.__dict__["_derived"].items()
              if k[0] in ("bf16", "bf16 packed")}
    assert copies and all(w.dtype == torch.bfloat16 for w in copies.values())
    again = [p.Y for p in bf16.prepare_many(pairs)]
    assert all(np.array_equal(a, b) for a, b in zip(low, again))
    assert all(conv.__dict__["_derived"][k][1] is w for k, w in copies.items())
    after = [p.Y for p in fp32.prepare_many(pairs)]
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
    pp = padded_batch(pairs, net.cfg)
    with torch.inference_mode():
        plain = infer_pairs(net, pp)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            auto = infer_pairs(net, pp)
    assert torch.equal(infer_pairs(net, pp), plain)
    assert 0 < (auto.float() - plain).abs().max() < 0.05
    with torch.no_grad():
        conv.lin_query.weight.mul_(2.0)
    moved = [p.Y for p in bf16.prepare_many(pairs)]
    assert any(not np.array_equal(a, b) for a, b in zip(low, moved))


def test_bf16_packed_weights_give_the_plain_products(monkeypatch):
    """A few rows' bf16 products read oneDNN's packed weights (``PACKED_ROWS``): the same Y as
    the plain bf16 product, bit for bit."""
    from coid.matchers.dmgm import DmgmMatcher
    from coid.models import padded

    if not padded.packed_available():
        pytest.skip("this torch has no oneDNN linear on packed weights")
    net = model(**AUTHORS)
    pairs = [tiny_pair(8, n_common=6, extra_a=2, extra_b=1), tiny_pair(9, n_common=4)]
    bf16 = DmgmMatcher(model=net).with_options(precision="bf16")
    packed = [p.Y for p in bf16.prepare_many(pairs)]
    assert any(k[0] == "bf16 packed" for k in net.psi.convs[0].__dict__["_derived"])
    monkeypatch.setattr(padded, "PACKED_ROWS", 0)
    plain = [p.Y for p in bf16.prepare_many(pairs)]
    assert all(np.array_equal(a, b) for a, b in zip(packed, plain))


def test_sorted_batches_keep_each_pairs_y_and_the_input_order():
    """The matcher sorts pairs by size into padded batches built straight from the
    observations (``padded_batch``) and runs attention head by head with the projections'
    bias added late from 8 pairs a batch: each pair's Y is the one it gets alone (the plain
    path, bias in the product), in the input order, and the floor's batches are the same."""
    from coid.bench import network_batches
    from coid.matchers.dmgm import DmgmMatcher
    from coid.models.padded import padded_batch, padded_pairs

    net = model(**AUTHORS)
    pairs = [tiny_pair(20 + k, n_common=3 + k % 5, extra_a=k % 3, extra_b=(2 * k) % 4)
             for k in range(14)]
    got = padded_batch(pairs, net.cfg)
    want = padded_pairs([pair_item(p, net.cfg) for p in pairs])
    for f in ("x_a", "x_b", "att_a", "att_b", "adj_a", "adj_b", "mask_a", "mask_b", "p_a", "p_b"):
        assert torch.equal(getattr(got, f), getattr(want, f)), f
    assert got.sizes == want.sizes
    m = DmgmMatcher(model=net, batch_size=10)
    together = m.prepare_many(pairs)
    for p, t in zip(pairs, together):
        alone = m.prepare(p)
        assert t.swapped == alone.swapped and t.Y.shape == alone.Y.shape
        np.testing.assert_allclose(t.Y, alone.Y, rtol=0, atol=1e-6)
    batches = network_batches(m, pairs)
    assert [len(b) for b in batches] == [10, 4]
    sizes = [(len(v.a), len(v.b)) for b in batches for v in b]
    assert sizes == sorted(sizes) and len(sizes) == len(pairs)
