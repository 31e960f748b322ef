"""coid-track: causal (a frame's answer never depends on later frames) and the filtered
correction settles a frame that alone is ambiguous."""

from __future__ import annotations

import numpy as np
import pytest

from coid.data.types import Observation, Pair
from coid.matchers.registry import get_matcher
from coid.matchers.track import CorrectionFilter
from conftest import make_pair

CORRECTION = (4.2, 0.3)


def frame_pair(k: int, run: str = "001") -> Pair:
    p = make_pair(seed=k, offset=CORRECTION, noise=0.1)
    p.run, p.frame, p.pair_id = run, f"{k:04d}", k
    return p


def row_pair(k: int) -> Pair:
    """A row of cars 4 m apart: a sees cars 2-11, b cars 0-9 shifted by CORRECTION. Shifting a
    one car less far aligns nine cars instead of eight: alone, the frame is ambiguous."""
    xs = np.stack([np.arange(12) * 4.0, np.full(12, 20.0)], 1)

    def obs(idx, shift):
        w = xs[idx] + shift
        pos = np.stack([xs[idx, 0], np.full(len(idx), 1.5), xs[idx, 1]], 1)
        world = np.stack([w[:, 0], w[:, 1], np.ones(len(idx))], 1)
        return Observation(features=np.ones((len(idx), 900), np.float16),
                           pos=pos.astype(np.float32), pos_world=world.astype(np.float32),
                           label=np.full(len(idx), 2, np.int16), object_id=np.asarray(idx))

    a, b = obs(np.arange(2, 12), (0.0, 0.0)), obs(np.arange(10), CORRECTION)
    return Pair(a, b, pair_id=k, run="001", frame=f"{k:04d}")


def poses(matcher, pairs):
    return [e["relative_pose"] for _, e in matcher.prepare_many(pairs)]


def test_a_frame_answer_does_not_change_when_later_frames_are_appended():
    seq = [frame_pair(k) for k in range(8)]
    short = poses(get_matcher("coid-track"), seq[:5])
    full = poses(get_matcher("coid-track"), seq)
    for a, b in zip(short, full[:5]):
        assert a["t"] == pytest.approx(b["t"], abs=1e-12)
    one_by_one = get_matcher("coid-track")
    stepped = [poses(one_by_one, [p])[0] for p in seq]
    assert all(a["t"] == pytest.approx(b["t"], abs=1e-12) for a, b in zip(stepped, full))


def test_the_filtered_correction_settles_an_ambiguous_frame():
    seq = [frame_pair(k) for k in range(6)] + [row_pair(6)]
    alone = poses(get_matcher("coid"), seq[-1:])[0]
    assert abs(alone["t"][0] - CORRECTION[0]) > 2.0  # the zero-mean prior picks the wrong car
    tracked = poses(get_matcher("coid-track", process_sigma=0.05, measurement_sigma=1.0),
                    seq)[-1]
    assert tracked["t"] == pytest.approx(list(CORRECTION), abs=0.3)
    # a gap longer than track_max_gap starts afresh: the frame is alone again
    seq[-1].frame = "0020"
    restarted = poses(get_matcher("coid-track", process_sigma=0.05, measurement_sigma=1.0),
                      seq)[-1]
    assert restarted["t"] == pytest.approx(alone["t"], abs=1e-9)


def test_the_filter_s_correction_stands_with_several_gnss_hypotheses():
    # gnss_hypotheses chooses among corrections about no prior: where the filter predicts one,
    # that correction is the pose, as with one hypothesis
    seq = [frame_pair(k) for k in range(6)] + [row_pair(6)]
    options = {"process_sigma": 0.05, "measurement_sigma": 1.0}
    one = poses(get_matcher("coid-track", **options), seq)
    several = poses(get_matcher("coid-track", gnss_hypotheses=3, **options), seq)
    assert several[-1]["t"] == pytest.approx(one[-1]["t"], abs=1e-9)
    assert several[-1]["t"] == pytest.approx(list(CORRECTION), abs=0.3)


def test_the_filter_follows_a_drifting_correction():
    kf = CorrectionFilter(0, np.zeros(2), q=0.05, r=0.5)
    for k in range(1, 30):
        kf.update(k, np.array([0.1 * k, 0.0]))
    x, _, s = kf.predict(31)
    assert x[0] == pytest.approx(3.1, abs=0.2) and x[2] == pytest.approx(0.1, abs=0.03)
    assert np.sqrt(s[0, 0]) < 1.0


def test_drifting_gnss_normals_are_correlated_in_frame_order_and_stationary():
    from coid.data.perturb import markov_gnss_normals

    n = 4000
    runs = np.array(["001"] * n + ["002"] * n)
    frames = np.concatenate([np.arange(n), np.arange(n)[::-1]]).astype(float)  # 002 reversed
    arrays = {"graph_ptr": np.arange(4 * n + 1)}
    z = markov_gnss_normals(arrays, runs, frames, tau_frames=20.0, seed=0)
    a = z[0:2 * n:2, 0]  # vehicle a of run 001, in frame order
    assert np.corrcoef(a[:-1], a[1:])[0, 1] == pytest.approx(np.exp(-1 / 20), abs=0.03)
    assert z[:, :2].std() == pytest.approx(1.0, abs=0.1)
    b = z[2 * n::2, 0][::-1]  # run 002's pairs were given in reverse frame order
    assert np.corrcoef(b[:-1], b[1:])[0, 1] > 0.9
    assert abs(np.corrcoef(z[0:2 * n:2, 0], z[1:2 * n:2, 0])[0, 1]) < 0.1  # vehicles apart
    fresh = markov_gnss_normals(arrays, runs, frames, tau_frames=1e-6, seed=0)[0:2 * n:2, 0]
    assert abs(np.corrcoef(fresh[:-1], fresh[1:])[0, 1]) < 0.05


@pytest.mark.parametrize("method", ["coid-track", "coid-nognss-track"])
def test_two_agent_pairs_of_one_run_keep_separate_tracks(method):
    """In a scene of several agents every agent pair of a run has its own track: the estimate
    of agents (0, 1) is no prior for agents (0, 2) at the next frame."""
    m = get_matcher(method)

    def agents(p, i, j):
        p.a.meta["agent_id"], p.b.meta["agent_id"] = i, j
        return p

    first = agents(frame_pair(1), 0, 1)
    m.prepare_many([first])
    assert m.prior(agents(frame_pair(2), 0, 1)) is not None
    assert m.prior(agents(frame_pair(2), 0, 2)) is None
