"""The integrator's call: ``coid.match(obs_a, obs_b)`` and the JSON it reads and writes.

An observation in JSON (one vehicle, n objects)::

    {"features": [[...], ...],   # n x 900 HOG rows (needed by hog, coid*, the networks)
     "pos": [[x, y, z], ...],    # n x 3 camera frame, metres: x right, y down, z forward
     "pos_world": [[x, y, z], ...],  # optional: n x 3 world frame through the GNSS pose
     "label": [2, 0, ...],       # optional: COCO class ids
     "pix": [[u, v], ...],       # optional: image centres, pixels
     "box_size": [[l, w, h], ...],  # optional: 3D box full sizes, metres (with box_yaw)
     "box_yaw": [0.3, ...],      # optional: box yaw about the frame's vertical axis, radians
     "frame": "camera"}          # optional: "camera" (default) or "lidar" (x forward, y left, z up)

Both are specified as JSON Schema in ``coid/data/schema/`` (observation.schema.json,
answer.schema.json). The answer::

    {"method": "gnss-consensus", "threshold": 3.0,
     "matches": [{"a": 0, "b": 3, "confidence": 0.93}, ...],
     "non_covisible_a": [4, 5], "non_covisible_b": [0]}
"""

from __future__ import annotations

import json
from itertools import chain

import numpy as np

from coid.data.jsonio import answer, dumps
from coid.data.types import CLASS_NAMES, FEATURE_DIM, FRAMES, DataError, Observation, Pair
from coid.matchers.base import is_finite_number, is_number
from coid.matchers.cli import method_help, parse_option
from coid.matchers.registry import get_matcher
from coid.matchers.sensorpose import sensor_a_to_b

DEFAULT_METHOD = "gnss-consensus"  # the best shipped method on the CAD dev runs (see README)
DEFAULT_NO_WORLD = "geometric-nognss"  # the best one that needs no world positions
_MATCHERS: dict = {}


def _numbers_only(v, integer: bool) -> bool:
    """Whether ``v`` is a (nested) list of JSON numbers (whole ones with ``integer``): no
    booleans, strings or nulls, which numpy would silently convert."""
    level = v
    while isinstance(level, (list, tuple)):  # one level of nesting at a time, in C loops
        kinds = set(map(type, level))
        if kinds <= {list, tuple} and kinds:
            level = list(chain.from_iterable(level))
        elif kinds <= {int, float}:
            return not integer or float not in kinds or all(
                x.is_integer() for x in level if type(x) is float)
        else:
            return all(_one_number_only(x, integer) for x in level)  # mixed: element by element
    return _one_number_only(level, integer)


def _one_number_only(v, integer: bool) -> bool:
    if isinstance(v, (list, tuple)):
        return all(_one_number_only(x, integer) for x in v)
    if isinstance(v, np.ndarray):
        return v.dtype.kind in ("iu" if integer else "iuf")
    return is_number(v) and (not integer or float(v).is_integer())


def _array(d: dict, key: str, width: int | None, where: str, dtype=np.float32, rows=None):
    if not _numbers_only(d[key], np.dtype(dtype).kind in "iu"):
        kind = "whole numbers" if np.dtype(dtype).kind in "iu" else "numbers"
        raise DataError(f"{where}: '{key}' must hold {kind} only (no booleans, strings or null)")
    try:
        a = np.asarray(d[key], dtype=dtype)
    except (ValueError, TypeError, OverflowError) as e:  # ragged; a class id beyond int16
        raise DataError(f"{where}: '{key}' is not a numeric array ({e})") from None
    if width is not None and (a.ndim != 2 or a.shape[1] != width) and not (a.size == 0):
        raise DataError(f"{where}: '{key}' has shape {list(a.shape)}, expected [n, {width}]")
    if width is not None and a.size == 0:
        a = a.reshape(0, width)
    if width is None and a.ndim != 1:
        raise DataError(f"{where}: '{key}' has shape {list(a.shape)}, expected [n]")
    if rows is not None and len(a) != rows:
        raise DataError(f"{where}: '{key}' has {len(a)} rows, 'pos' has {rows}")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise DataError(f"{where}: '{key}' holds NaN or infinite values")
    return a


def observation_from_dict(d: dict, where: str = "observation") -> Observation:
    """An Observation from the JSON schema above; malformed input raises DataError."""
    if not isinstance(d, dict):
        raise DataError(f"{where}: expected a JSON object with 'pos' (and 'features', ...)")
    unknown = set(d) - {"features", "pos", "pos_world", "label", "pix", "object_id", "box_size",
                        "box_yaw", "frame"}
    if unknown:
        raise DataError(f"{where}: unknown keys {sorted(unknown)}")
    if "pos" not in d:
        raise DataError(f"{where}: missing 'pos' (n x 3 camera-frame positions)")
    pos = _array(d, "pos", 3, where)
    n = len(pos)
    feats = (_array(d, "features", FEATURE_DIM, where, rows=n) if "features" in d
             else np.zeros((n, 0), np.float32))
    opt = {}
    if "pos_world" in d:
        opt["pos_world"] = _array(d, "pos_world", 3, where, rows=n)
    if "pix" in d:
        opt["pix"] = _array(d, "pix", 2, where, rows=n)
    if "label" in d:
        opt["label"] = _array(d, "label", None, where, np.int16, rows=n)
        bad = sorted(set(opt["label"].tolist()) - {*CLASS_NAMES, -1})
        if bad:
            raise DataError(f"{where}: 'label' holds classes {bad} outside the known ones "
                            f"({', '.join(f'{k} {v}' for k, v in CLASS_NAMES.items())}, -1 none)")
    if "object_id" in d:
        opt["object_id"] = _array(d, "object_id", None, where, np.int64, rows=n)
        if len(np.unique(opt["object_id"])) < n:
            raise DataError(f"{where}: 'object_id' repeats an id: ids must be unique")
    if ("box_size" in d) != ("box_yaw" in d):
        raise DataError(f"{where}: 'box_size' and 'box_yaw' go together (a box needs both)")
    if "box_size" in d:
        opt["box_size"] = _array(d, "box_size", 3, where, rows=n)
        opt["box_yaw"] = _array(d, "box_yaw", None, where, rows=n)
        if (opt["box_size"] < 0).any():
            raise DataError(f"{where}: 'box_size' holds negative sizes")
    if "frame" in d:
        if d["frame"] not in FRAMES:
            raise DataError(f"{where}: 'frame' is {d['frame']!r}, expected one of "
                            f"{', '.join(FRAMES)}")
        opt["frame"] = d["frame"]
    return Observation(features=feats, pos=pos, **opt)


def _matcher(method: str, checkpoint=None):
    key = (method, str(checkpoint))
    if key not in _MATCHERS:
        kwargs = {"checkpoint": checkpoint} if checkpoint else {}
        _MATCHERS[key] = get_matcher(method, **kwargs)
    return _MATCHERS[key]


def match(obs_a: Observation | dict, obs_b: Observation | dict, method: str | None = None,
          threshold: float | None = None, checkpoint=None, prior_pose: dict | None = None,
          **options) -> dict:
    """Correspondences between two observations, each with a confidence, and the objects of
    each side found non-covisible. ``method`` None takes the best shipped method, or the best one
    needing no world positions when either side has none; ``options`` are the method's own
    (its ``DEFAULTS``), checked.

    Methods that estimate the relative pose (coid, coid-nognss) return it as ``relative_pose``
    with its uncertainty, and with ``sensor_a_to_b``, the 4x4 transform from a's sensor frame to
    b's (every method that estimates a pose gives it); ``prior_pose`` (coid-nognss) starts from
    an earlier answer's ``relative_pose`` (in a live stack, the previous frame's), which settles
    near-ties when few objects are covisible."""
    a = obs_a if isinstance(obs_a, Observation) else observation_from_dict(obs_a, "observation a")
    b = obs_b if isinstance(obs_b, Observation) else observation_from_dict(obs_b, "observation b")
    if method is None:
        method = DEFAULT_METHOD if a.pos_world is not None and b.pos_world is not None \
            else DEFAULT_NO_WORLD
    if threshold is not None and not is_finite_number(threshold):
        raise DataError(f"threshold must be a number, got {threshold!r}")
    m = _matcher(method, checkpoint)
    pair = Pair(a, b)
    m.check(pair)
    if prior_pose is not None:
        if not m.takes_prior_pose:
            raise DataError(f"method '{method}' takes no prior_pose; coid-nognss does")
        _check_prior_pose(prior_pose)
        options["prior_pose"] = prior_pose
    if options:
        m = m.with_options(**options)
    threshold = m.threshold_for(pair) if threshold is None else threshold
    res = m.match(pair, threshold)
    pose = res.extra.get("relative_pose")
    if pose is not None:
        t_ab = sensor_a_to_b(pair, pose, res.pairs)
        pose = pose if t_ab is None else {**pose, "sensor_a_to_b": t_ab.tolist()}
    return answer(method, threshold, res.pairs, res.confidence, len(a), len(b), pose)


def match_many(observations: list, method: str | None = None, threshold: float | None = None,
               checkpoint=None, **options) -> dict:
    """One identity per physical object across N agents' observations (Observations or dicts),
    cycle-consistent (``coid.matchers.joint``): ``identities`` lists, per identity, each
    agent's object index or -1 where that agent did not see it; ``pairs`` gives, for every agent
    pair a < b, the matches the identities imply and the relative pose (bird's-eye a -> b, fit
    on them where two or more; else the pairwise matcher's own, where it has one), with
    ``sensor_a_to_b`` as ``match`` gives it."""
    from coid.matchers.joint import pair_pose, solve

    if not isinstance(observations, (list, tuple)) or len(observations) < 2:
        raise DataError("match_many takes a list of two or more observations")
    obs = [o if isinstance(o, Observation) else observation_from_dict(o, f"observation {k}")
           for k, o in enumerate(observations)]
    if method is None:
        method = DEFAULT_METHOD if all(o.pos_world is not None for o in obs) \
            else DEFAULT_NO_WORLD
    if threshold is not None and not is_finite_number(threshold):
        raise DataError(f"threshold must be a number, got {threshold!r}")
    m = _matcher(method, checkpoint)
    if options:
        m = m.with_options(**options)
    threshold = m.threshold_for(Pair(obs[0], obs[1])) if threshold is None else threshold
    res = solve(m, obs, float(threshold))
    pairs = []
    for (k, q), found in res.joint.items():
        pose = pair_pose(obs[k], obs[q], found, res.pairwise[k, q])
        entry = {"a": k, "b": q, "matches": [{"a": int(i), "b": int(j), "confidence": float(c)}
                                             for (i, j), c in zip(found.pairs, found.confidence,
                                                                  strict=True)]}
        if pose is not None:
            entry["relative_pose"] = pose
        pairs.append(entry)
    return {"method": method, "threshold": float(threshold), "agents": len(obs),
            "identities": res.identities().tolist(), "pairs": pairs}


def _check_prior_pose(prior_pose) -> None:
    ok = isinstance(prior_pose, dict) and {"yaw_deg", "t"} <= set(prior_pose)
    if ok:
        t = np.asarray(prior_pose["t"], dtype=object).ravel()
        ok = is_finite_number(prior_pose["yaw_deg"]) and len(t) == 2 and all(
            map(is_finite_number, t))
    if not ok:
        raise DataError("prior_pose must be an object with a number 'yaw_deg' and 't' [x, z]")


def read_observation(path: str) -> Observation:
    try:
        with open(path) as f:
            d = json.load(f)
    except OSError as e:
        raise DataError(f"{path}: cannot be read ({e.strerror})") from None
    except ValueError as e:
        raise DataError(f"{path}: not JSON ({e})") from None
    return observation_from_dict(d, path)


def add_parser(subparsers):
    p = subparsers.add_parser("match", help="match two observations given as JSON files")
    p.add_argument("a", help="observation of vehicle a (JSON, see README)")
    p.add_argument("b", help="observation of vehicle b")
    p.add_argument("--method", help=method_help(f"default: {DEFAULT_METHOD}, or "
                                                f"{DEFAULT_NO_WORLD} without world positions; "))
    p.add_argument("--threshold", type=float)
    p.add_argument("--checkpoint")
    p.add_argument("--option", type=parse_option, action="append", default=[],
                   metavar="KEY=VALUE", help="a method option (repeatable)")
    p.add_argument("--prior-pose", type=json.loads, metavar="JSON",
                   help="coid-nognss: an earlier answer's relative_pose, "
                   """e.g. '{"yaw_deg": 90, "t": [3, 20]}'""")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    out = match(read_observation(args.a), read_observation(args.b), args.method, args.threshold,
                args.checkpoint, args.prior_pose, **dict(args.option))
    print(dumps(out))
    return 0
