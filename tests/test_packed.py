"""Packed (base64) arrays in the observation JSON: the same answers as nested lists, and
one-line refusals of malformed ones."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from fault_rules import refused
from tiny_pairs import tiny_pair

import coid
from coid.bench import synthetic_pairs
from coid.data.jsonio import SCHEMAS, dumps
from coid.data.packed import observation_to_dict, pack, unpack
from coid.data.types import DataError, Observation, Pair


def wire(obs: Observation, how: str) -> dict:
    """``obs`` as ``coid match`` reads it from a file: written, then parsed."""
    return json.loads(json.dumps(observation_to_dict(obs, how)))


def old_wire(obs: Observation) -> dict:
    """The nested-list form as ``coid bench`` wrote it before packed arrays."""
    d = {"pos": obs.pos.tolist(), "features": obs.features.astype(np.float32).tolist()}
    for key in ("pos_world", "label", "pix", "box_size", "box_yaw"):
        if getattr(obs, key) is not None:
            d[key] = getattr(obs, key).tolist()
    return json.loads(json.dumps(d))


def boxed(p: Pair) -> Pair:
    """``p`` with 3D boxes on both sides, so the packed box arrays are read too."""
    def one(o, k):
        rng = np.random.default_rng(k)
        return Observation(features=o.features, pos=o.pos, pos_world=o.pos_world, label=o.label,
                           box_size=rng.uniform(1, 5, (len(o), 3)).astype(np.float32),
                           box_yaw=rng.uniform(-3, 3, len(o)).astype(np.float32))
    return Pair(one(p.a, 0), one(p.b, 1))


PAIRS = [tiny_pair(s) for s in range(3)] + synthetic_pairs(2, n=9) + [boxed(tiny_pair(7))]


@pytest.mark.parametrize("method", ["gnss-consensus", "hog", "coid", "coid-nognss"])
def test_both_encodings_and_the_old_path_give_the_same_answer(method):
    for p in PAIRS:
        want = dumps(coid.match(old_wire(p.a), old_wire(p.b), method))
        assert dumps(coid.match(wire(p.a, "json"), wire(p.b, "json"), method)) == want
        assert dumps(coid.match(wire(p.a, "base64"), wire(p.b, "base64"), method)) == want
        assert dumps(coid.match(p.a, p.b, method)) == want  # no JSON at all


def test_packed_observations_read_back_the_same_arrays():
    p = boxed(tiny_pair(3))
    d = wire(p.a, "base64")
    assert d["features"]["dtype"] == "float16" and d["pos"]["dtype"] == "float32"
    a, b = coid.observation_from_dict(d), coid.observation_from_dict(wire(p.a, "json"))
    for key in ("features", "pos", "pos_world", "box_size", "box_yaw", "label"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.dtype == y.dtype and np.array_equal(x, y), key
    assert a.features.flags.writeable  # a copy, not a view of the decoded bytes
    # float32 features are sent as float32, and float64 is read too
    f = np.random.default_rng(0).random((2, 900)).astype(np.float32)
    d = {"pos": pack(np.ones((2, 3)), "float64"), "features": pack(f)}
    assert d["features"]["dtype"] == "float32"
    assert np.array_equal(coid.observation_from_dict(d).features, f)
    empty = coid.observation_from_dict({"pos": pack(np.zeros((0, 3)))})
    assert empty.pos.shape == (0, 3) and empty.features.shape == (0, 0)


def _bad(**change):
    d = {"pos": pack(np.ones((2, 3))), "features": pack(np.ones((2, 900)), "float16")}
    for key, v in change.items():
        d[key] = {**d[key], **v} if isinstance(v, dict) and key in d else v
    return d


BAD = [
    (_bad(features={"dtype": "int8"}), "'features' has dtype 'int8'"),
    (_bad(features={"dtype": "float16", "shape": [3, 900]}), "'features' holds 3600 bytes"),
    (_bad(pos={"shape": [2, 3, 1]}), "'pos' has shape [2, 3, 1]"),
    (_bad(pos={"shape": [2, -3]}), "'pos' has shape [2, -3]"),
    (_bad(pos={"shape": [2, True]}), "'pos' has shape"),
    (_bad(pos=pack(np.ones((2, 4)))), "'pos' has shape [2, 4], expected [n, 3]"),
    (_bad(features=pack(np.ones((3, 900)))), "'features' has 3 rows, 'pos' has 2"),
    (_bad(features={"base64": "@@@@"}), "'features' is not valid base64"),
    (_bad(features={"base64": 7}), "'features' base64 must be a string"),
    (_bad(pos={"endian": "big"}), "needs exactly the keys dtype, shape and base64"),
    (_bad(features=pack(np.full((2, 900), np.nan), "float16")), "'features' holds NaN"),
    (_bad(pos=pack(np.full((2, 3), 1e300), "float64")), "'pos' holds NaN or infinite"),
    (_bad(label={"dtype": "float32", "shape": [2], "base64": "AAAAAAAAAAA="}),
     "'label' must hold whole numbers only"),
]


@pytest.mark.parametrize(("d", "message"), BAD, ids=[m for _, m in BAD])
def test_malformed_packed_arrays_are_refused_in_one_line(d, message, tmp_path, capsys):
    with pytest.raises(DataError) as e:
        coid.observation_from_dict(d)
    assert message in str(e.value) and "\n" not in str(e.value)
    path = tmp_path / "a.json"
    path.write_text(json.dumps(d))
    refused(capsys, "match", path, path, "--method", "hog", match=message)


def test_the_schema_takes_packed_arrays_and_refuses_malformed_ones():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((SCHEMAS / "observation.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    for p in PAIRS[:1] + PAIRS[-1:]:
        for how in ("json", "base64"):
            jsonschema.validate(wire(p.a, how), schema)
    for d, _ in BAD[:1] + BAD[7:10]:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(d, schema)


def test_unpack_reads_little_endian_bytes():
    raw = np.array([1.5, -2.0], dtype="<f4").tobytes()
    v = {"dtype": "float32", "shape": [2], "base64": base64.b64encode(raw).decode()}
    assert unpack(v, "x", "here", 1).tolist() == [1.5, -2.0]
    assert pack(np.array([1.5, -2.0], dtype=">f8"), "float32") == v
    with pytest.raises(ValueError):
        observation_to_dict(PAIRS[0].a, "text")


def test_bench_single_times_the_packed_wire(capsys):
    from coid.cli import main

    assert main(["bench", "--method", "gnss", "--single", "--wire", "base64", "--batch", "4",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["wire"] == "base64" and 0 < r["json_parse_ms_median"] < r["single_ms_median"]


def test_coid_match_reads_packed_files_as_it_reads_lists(tmp_path, capsys):
    from coid.cli import main

    p, out = PAIRS[0], {}
    for how in ("json", "base64"):
        for side, obs in (("a", p.a), ("b", p.b)):
            (tmp_path / f"{how}-{side}.json").write_text(json.dumps(observation_to_dict(obs, how)))
        capsys.readouterr()
        assert main(["match", str(tmp_path / f"{how}-a.json"), str(tmp_path / f"{how}-b.json"),
                     "--method", "coid"]) == 0
        out[how] = capsys.readouterr().out
    assert out["json"] == out["base64"] and json.loads(out["json"])["matches"]
