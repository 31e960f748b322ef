"""One rule for options: every matcher declares its DEFAULTS; an unknown option or a value of
the wrong type is refused with one line naming the valid ones, from the API and the CLI."""

from __future__ import annotations

import json

import pytest

import coid
from coid.cli import main
from coid.data.npz import from_pairs, save
from coid.data.types import DataError
from coid.matchers import OptionError, get_matcher
from coid.matchers.registry import METHODS, available_methods
from conftest import make_pair

LEARNING_FREE = [n for n, m in METHODS.items() if not m.learned]


def _usable(name: str) -> None:
    if METHODS[name].network is not None:
        pytest.importorskip("torch_geometric")
    if name not in available_methods():
        pytest.skip(f"{name}: no shipped weights installed")


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_refuses_an_unknown_option(name):
    _usable(name)
    with pytest.raises(OptionError) as e:
        get_matcher(name, inlierz=2.0)
    text = str(e.value)
    assert "\n" not in text and "'inlierz'" in text and name in text
    for key in get_matcher(name).DEFAULTS:
        assert key in text  # the valid ones are listed


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_takes_its_own_defaults_back(name):
    _usable(name)
    m = get_matcher(name)
    same = get_matcher(name, **m.DEFAULTS)
    assert same.options == m.options


@pytest.mark.parametrize("name,key,value", [
    ("gnss-consensus", "candidate_radius", "far"),
    ("gnss-consensus", "rotate", 1),
    ("geometric-nognss", "inlier", True),
    ("gnss", "assignment", "greedy"),
    ("coid", "hypotheses", 2.5),
    ("coid-nognss", "pose", "oracle"),
    ("coid-nognss", "prior_pose", [1, 2]),
])
def test_a_value_of_the_wrong_type_or_choice_is_refused(name, key, value):
    _usable(name)
    with pytest.raises(OptionError, match=f"option '{key}'"):
        get_matcher(name, **{key: value})


def test_an_int_passes_for_a_float_and_is_kept_as_one():
    m = get_matcher("gnss-consensus", candidate_radius=0)
    assert m.options["candidate_radius"] == 0.0 and isinstance(m.options["candidate_radius"],
                                                               float)


def test_with_options_checks_and_leaves_the_original_alone():
    m = get_matcher("gnss-consensus")
    n = m.with_options(candidate_radius=0)
    assert n.options["candidate_radius"] == 0.0 and m.options["candidate_radius"] == 8.0
    with pytest.raises(OptionError, match="candidate_radus"):
        m.with_options(candidate_radus=0)
    pair = make_pair(offset=(4.0, -3.0))
    assert m.match(pair).extra["relative_pose"]["t"] == pytest.approx([4.0, -3.0], abs=0.1)
    assert n.match(pair).extra["relative_pose"]["t"] == [0.0, 0.0]  # no candidate: no correction
    assert n.threshold == m.threshold


def test_learning_free_methods_take_no_checkpoint():
    for name in LEARNING_FREE:
        with pytest.raises(DataError, match="no checkpoint"):
            get_matcher(name, checkpoint="x.npz")


def test_the_api_takes_the_method_positionally_and_refuses_a_typo():
    pair = make_pair()
    a, b = ({"pos": o.pos.tolist(), "pos_world": o.pos_world.tolist()} for o in (pair.a, pair.b))
    assert coid.match(a, b, "gnss")["method"] == "gnss"
    out = coid.match(a, b, "gnss-consensus", candidate_radius=0)
    assert out["method"] == "gnss-consensus"
    with pytest.raises(OptionError, match="candidate_radus"):
        coid.match(a, b, "gnss-consensus", candidate_radus=0)


@pytest.fixture(scope="module")
def pairs_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("opt") / "pairs.npz"
    pairs = [make_pair(seed=s) for s in range(4)]
    for k, p in enumerate(pairs):
        p.run, p.pair_id = "001" if k < 2 else "002", k
    save(path, from_pairs(pairs))
    return str(path)


@pytest.mark.parametrize("name", LEARNING_FREE)
def test_the_cli_refuses_a_typo_in_one_line(capsys, pairs_file, name):
    code = main(["evaluate", pairs_file, "--method", name, "--option", "candidate_radus=0"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "candidate_radus" in err and "its options:" in err


def test_the_cli_takes_a_valid_option(capsys, pairs_file):
    assert main(["evaluate", pairs_file, "--method", "gnss-consensus", "--threshold", "3",
                 "--option", "candidate_radius=0", "--option", "rotate=true", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threshold_source"] == "given" and out["n_pairs"] == 4


def test_the_cli_refuses_a_wrong_type_in_one_line(capsys, pairs_file):
    code = main(["evaluate", pairs_file, "--method", "gnss-consensus", "--option", "rotate=2"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "'rotate' takes true or false" in err


def test_the_api_refuses_a_bad_threshold_or_prior_pose_in_one_line():
    pair = make_pair()
    a, b = ({"pos": o.pos.tolist(), "pos_world": o.pos_world.tolist()} for o in (pair.a, pair.b))
    with pytest.raises(DataError, match="threshold must be a number"):
        coid.match(a, b, "gnss", threshold="x")
    with pytest.raises(DataError, match="prior_pose must be"):
        coid.match(a, b, "coid-nognss", prior_pose={"yaw_deg": "a", "t": [0, 0]})
    with pytest.raises(DataError, match="takes no prior_pose"):
        coid.match(a, b, "gnss", prior_pose={"yaw_deg": 0, "t": [0, 0]})


def test_without_features_coid_answers_and_hog_says_what_is_missing():
    pair = make_pair()
    a, b = ({"pos": o.pos.tolist(), "pos_world": o.pos_world.tolist()} for o in (pair.a, pair.b))
    if "coid" not in available_methods():
        pytest.skip("no shipped coid weights")
    assert coid.match(a, b, "coid")["matches"]  # on the geometry-only weights
    with pytest.raises(DataError, match="needs appearance features"):
        coid.match(a, b, "hog")


def test_a_network_refuses_a_batch_size_below_one():
    _usable("dmgm")
    with pytest.raises(OptionError, match="batch_size"):
        get_matcher("dmgm", batch_size=0)
    with pytest.raises(OptionError, match="batch_size"):
        get_matcher("dmgm").with_options(batch_size=0)
