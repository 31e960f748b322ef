"""Packed arrays in the observation JSON: a dense array as little-endian bytes in base64.

A live stack does not send 900 HOG numbers an object as decimal text: parsing that text costs
more than the match. Wherever the observation JSON takes a nested list of numbers for a float
array (``features``, ``pos``, ``pos_world``, ``pix``, ``box_size``, ``box_yaw``), it also takes::

    {"dtype": "float16" | "float32" | "float64", "shape": [n, d], "base64": "..."}

the array's C-order bytes, little-endian, base64-encoded (RFC 4648, with padding). The
receiver converts it to the same dtype as the nested list (float32), so the same values give the
same answer in either encoding.
"""

from __future__ import annotations

import base64
import binascii
import math

import numpy as np

from coid.data.types import DataError

DTYPES = {"float16": np.dtype("<f2"), "float32": np.dtype("<f4"), "float64": np.dtype("<f8")}
KEYS = {"dtype", "shape", "base64"}
WIRES = ("json", "base64")  # how observation_to_dict writes the float arrays


def pack(a: np.ndarray, dtype: str = "float32") -> dict:
    """``a`` [*shape] as a packed array of ``dtype`` (values cast, little-endian, C order)."""
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    a = np.ascontiguousarray(a, dtype=DTYPES[dtype])
    return {"dtype": dtype, "shape": list(a.shape),
            "base64": base64.b64encode(a.tobytes()).decode("ascii")}


def is_packed(v) -> bool:
    return isinstance(v, dict)


def unpack(v: dict, key: str, where: str, ndim: int) -> np.ndarray:
    """The array of packed ``v`` [*shape] (its own dtype, read-only); a malformed one raises
    DataError in one line naming ``key``."""
    if set(v) != KEYS:
        raise DataError(f"{where}: '{key}' as an object needs exactly the keys dtype, shape and "
                        f"base64, got {sorted(v)}")
    dtype, shape, text = v["dtype"], v["shape"], v["base64"]
    if not isinstance(dtype, str) or dtype not in DTYPES:
        raise DataError(f"{where}: '{key}' has dtype {dtype!r}, expected one of "
                        f"{', '.join(DTYPES)}")
    if not (isinstance(shape, list) and len(shape) == ndim
            and all(type(s) is int and s >= 0 for s in shape)):
        want = "[n, d]" if ndim == 2 else "[n]"
        raise DataError(f"{where}: '{key}' has shape {shape!r}, expected {want} of whole "
                        "numbers >= 0")
    if not isinstance(text, str):
        raise DataError(f"{where}: '{key}' base64 must be a string")
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as e:
        raise DataError(f"{where}: '{key}' is not valid base64 ({e})") from None
    want = math.prod(shape) * DTYPES[dtype].itemsize  # Python ints: no overflow to wrap
    if len(raw) != want:
        raise DataError(f"{where}: '{key}' holds {len(raw)} bytes, but shape {shape} of "
                        f"{dtype} needs {want}")
    return np.frombuffer(raw, DTYPES[dtype]).reshape(shape)


_FLOAT_ROWS = ("pos", "pos_world", "pix", "box_size", "box_yaw")


def observation_to_dict(obs, wire: str = "json") -> dict:
    """An Observation in the JSON form ``coid match`` reads (``coid.api``). ``wire`` ``json``
    writes nested lists; ``base64`` packs the float arrays: ``features`` as float16 where they
    are float16 (CAD's HOG), else float32, and the positions as float32 (what the reader keeps),
    so either form gives the same Observation back."""
    if wire not in WIRES:
        raise ValueError(f"wire must be one of {', '.join(WIRES)}, got {wire!r}")

    def put(a, dtype="float32"):
        return pack(a, dtype) if wire == "base64" else np.asarray(a, np.float32).tolist()

    d = {"pos": put(obs.pos)}
    if obs.features is not None and obs.features.size:
        d["features"] = put(obs.features, "float16" if obs.features.dtype == np.float16
                            else "float32")
    for key in _FLOAT_ROWS[1:]:
        if getattr(obs, key) is not None:
            d[key] = put(getattr(obs, key))
    if obs.label is not None:  # object_id, the ground truth, is no matcher's input
        d["label"] = np.asarray(obs.label).tolist()
    if obs.frame != "camera":
        d["frame"] = obs.frame
    return d
