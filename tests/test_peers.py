"""The field's peers on small hand-built pairs: CBM, prior-free box registration, pygmtools."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import coid
from coid.data.types import Observation, Pair
from coid.matchers import get_matcher
from coid.matchers.boxreg import sinkhorn_dustbin
from coid.matchers.cbm import consensus, rotation
from coid.matchers.registry import METHODS, missing

SCENE = np.array([[0.0, 10.0], [6.0, 14.0], [-7.0, 20.0], [3.0, 27.0], [-2.0, 33.0],
                  [9.0, 38.0]])


def bev_obs(xz: np.ndarray, ids, world: np.ndarray | None = None, seed: int = 0) -> Observation:
    n = len(xz)
    pos = np.stack([xz[:, 0], np.full(n, 1.5), xz[:, 1]], 1).astype(np.float32)
    pw = None if world is None else np.c_[world, np.zeros(n)].astype(np.float32)
    feat = np.random.default_rng(seed).random((n, 900)).astype(np.float16)
    return Observation(features=feat, pos=pos, pos_world=pw, label=np.full(n, 2, np.int16),
                       object_id=np.asarray(ids))


def world_pair(outlier_offset: float = 5.0) -> Pair:
    """Six shared objects off by a 0.8 m GNSS error, plus one object each side that lie
    ``outlier_offset`` metres apart: close, yet not one object."""
    rng = np.random.default_rng(1)
    lone_a, lone_b = np.array([[15.0, 22.0]]), np.array([[15.0 + outlier_offset, 22.0]])
    wa = np.r_[SCENE, lone_a]
    wb = np.r_[SCENE + [0.8, -0.3] + 0.1 * rng.normal(size=SCENE.shape), lone_b]
    ids_a, ids_b = list(range(6)) + [100], list(range(6)) + [200]
    return Pair(bev_obs(wa, ids_a, wa), bev_obs(wb, ids_b, wb, seed=1), 0, "001")


def turned_pair(yaw_deg: float = 70.0) -> Pair:
    """b sees the six shared objects turned by ``yaw_deg`` and moved, plus one of its own."""
    r = rotation(np.radians(yaw_deg))
    b = SCENE @ r.T + [4.0, -3.0]
    b = np.r_[b, [[-12.0, 5.0]]]
    return Pair(bev_obs(SCENE, range(6)), bev_obs(b, list(range(6)) + [300], seed=1), 0, "001")


def matched(m) -> set:
    return {tuple(map(int, p)) for p in m.pairs}


def test_cbm_consensus_rejects_a_planted_outlier_pairing():
    pair = world_pair()
    a, b = pair.a.world_xy.astype(float), pair.b.world_xy.astype(float)
    chosen, count = consensus(a, b, np.ones((7, 7), bool), np.radians(10), 3.0, 1.0, 20.0)
    assert count == 6 and not chosen[6, 6]
    assert {tuple(map(int, p)) for p in np.argwhere(chosen)} == {(k, k) for k in range(6)}
    # a distance gate that lets the outlier through (gnss at 7.75 m) takes it; cbm does not
    assert (6, 6) in matched(get_matcher("gnss").match(pair))
    m = get_matcher("cbm", threshold=6.0, matches="consensus").match(pair)
    assert matched(m) == {(k, k) for k in range(6)}
    # by default every pair is gated on its residual under the consensus' pose
    assert matched(get_matcher("cbm", threshold=3.0).match(pair)) == {(k, k) for k in range(6)}
    pose = m.extra["relative_pose"]
    assert np.allclose(pose["t"], [0.8, -0.3], atol=0.3) and pose["n_matches"] == 6


def test_cbm_noprior_needs_its_rotation_sweep_for_a_turned_view():
    pair = turned_pair(70.0)
    swept = get_matcher("cbm-noprior").match(pair)
    assert matched(swept) == {(k, k) for k in range(6)}
    assert abs(swept.extra["relative_pose"]["yaw_deg"] - 70.0) < 2.0
    paper = get_matcher("cbm-noprior", rotations=1).match(pair)
    assert len(matched(paper) & {(k, k) for k in range(6)}) < 6


def test_sinkhorn_with_dustbin_gives_each_real_row_and_column_mass_one():
    scores = np.array([[8.0, 0.0, 0.0], [0.0, 8.0, 0.0], [0.0, 0.0, 0.0]])
    plan = sinkhorn_dustbin(scores, dustbin=1.0, iters=200)
    assert np.allclose(plan[:-1].sum(1), 1.0, atol=1e-6)
    assert np.allclose(plan[:, :-1].sum(0), 1.0, atol=1e-6)
    assert plan[2, -1] > 0.5 and plan[0, 0] > 0.8  # the row with no partner goes to the dustbin


def test_boxreg_registers_a_turned_view_without_a_prior():
    m = get_matcher("boxreg-noprior").match(turned_pair(125.0))
    assert matched(m) == {(k, k) for k in range(6)}
    assert abs(m.extra["relative_pose"]["yaw_deg"] - 125.0) < 2.0


@pytest.mark.parametrize("name", ["cbm", "cbm-noprior", "boxreg-noprior"])
def test_pose_peers_answer_through_coid_match(name):
    pair = world_pair() if name == "cbm" else turned_pair()
    answer = coid.match(pair.a, pair.b, method=name)
    assert answer["method"] == name and "relative_pose" in answer
    assert len(answer["matches"]) >= 5


# -- pygmtools (the gm extra) ----------------------------------------------------------------
GM = [n for n, m in METHODS.items() if m.extra == "gm"]


def test_gm_rows_say_which_extra_they_need_where_it_is_absent():
    for name in GM:
        assert missing(name) in (None, "the 'gm' extra")


@pytest.mark.parametrize("name", GM)
def test_gm_solvers_match_a_small_pair(name):
    pytest.importorskip("pygmtools")
    pair = world_pair(outlier_offset=15.0)
    m = get_matcher(name, threshold=0.5 if name == "gm-sinkhorn" else 0.1).match(pair)
    assert {(k, k) for k in range(6)} <= matched(m) | {(6, 6)}
    assert (6, 6) not in matched(m)


def test_gm_sinkhorn_rows_sum_to_one_with_the_dustbin():
    pytest.importorskip("pygmtools")
    matcher = get_matcher("gm-sinkhorn", max_iter=201)  # odd: the last step normalises rows
    x = matcher.prepare(world_pair(outlier_offset=15.0))
    dustbin = 1.0 - x.sum(1)
    assert (dustbin > -1e-6).all() and (x.sum(0) < 1 + 1e-2).all()
    assert dustbin[6] > 0.6 and (dustbin[:6] < 0.2).all()


BLOCKED = """
import socket
def refuse(*a, **k):
    raise OSError("network blocked by the test")
socket.socket.connect = refuse
socket.create_connection = refuse
import pygmtools
from coid.matchers import get_matcher
import tests_peers_pair as tp
for name in %r:
    m = get_matcher(name).match(tp.world_pair(9.0))
    assert len(m.pairs) >= 5, name
print("ok", pygmtools.__version__)
"""


def test_pygmtools_and_its_numpy_solvers_work_with_the_network_blocked(tmp_path):
    pytest.importorskip("pygmtools")
    (tmp_path / "tests_peers_pair.py").write_text(open(__file__).read())
    out = subprocess.run([sys.executable, "-c", BLOCKED % (GM,)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ok")


def test_demo_names_the_extra_that_absent_rows_need(monkeypatch):
    from coid import demo
    from coid.matchers import registry

    real = registry.resolve

    def without_gm(target):
        if isinstance(target, str) and target.startswith("coid.matchers.gm:"):
            raise ImportError("no pygmtools", name="pygmtools")
        return real(target)

    monkeypatch.setattr(registry, "resolve", without_gm)
    assert not set(GM) & set(registry.available_methods())
    line = demo.absent_rows()
    assert all(name in line for name in GM) and "'gm' extra" in line


def test_gm_sinkhorn_decision_is_pygmtools_unmatch_hungarian():
    pytest.importorskip("pygmtools")
    from coid.matchers.gm import unmatched_hungarian

    matcher = get_matcher("gm-sinkhorn")
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.random((5, 7)) * (rng.random((5, 7)) > 0.3)
        for tau in (0.1, 0.5, 0.8):
            ours = {tuple(p) for p in matcher.decide(x, tau).pairs.tolist()}
            theirs = {tuple(p) for p in unmatched_hungarian(x, tau).tolist()
                      if x[p[0], p[1]] > tau}
            assert ours == theirs


def test_peers_run_through_the_report(tmp_path):
    pytest.importorskip("matplotlib")
    import json

    from coid.cli import main
    from coid.data.npz import from_pairs, save
    from coid.sim.synthetic import generate_pairs

    data = tmp_path / "syn.npz"
    save(data, from_pairs(generate_pairs(36, seed=5, n_runs=6)))
    names = ["cbm", "boxreg-noprior"] + (["gm-sinkhorn"] if not missing("gm-sinkhorn") else [])
    argv = ["report", str(data), "--runs", "003-005", "--calibrate-runs", "000-002", "--out",
            str(tmp_path / "r"), "--sweep-max-pairs", "8", "--n-boot", "20", "--depth-levels",
            "0,1", "--gnss-levels", "0,3", "--qualitative", "0", "--no-progress",
            "--sweep-method", "cbm"]
    for name in names:
        argv += ["--method", name]
    assert main(argv) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert set(names) <= set(numbers["methods"])
