"""YAML of the OpenCOOD family, read with a safe loader that builds numpy values and nothing else.

OPV2V and V2XSet write plain YAML. V2V4Real's files were dumped from numpy values with PyYAML's
full dumper (ucla-mobility/V2V4Real issue #5 shows one): a scalar is
``!!python/object/apply:numpy.core.multiarray.scalar [dtype, !!binary bytes]``, an array is
``!!python/object/apply:numpy.core.multiarray._reconstruct`` with
``args: [!!python/name:numpy.ndarray, (0,), b]`` and
``state: (version, shape, dtype, fortran order, !!binary bytes)``, and a dtype is
``!!python/object/apply:numpy.dtype`` with ``args: [f8, false, true]`` and ``state: (3, <, ...)``.

``yaml.SafeLoader`` refuses those tags. The loader here adds constructors for exactly these four
(under numpy 1's ``numpy.core`` and numpy 2's ``numpy._core`` names) and ``!!python/tuple``; they
build numeric numpy values from the bytes and call nothing named in the file. Every other
``python/...`` tag stays refused, so a file cannot make the loader run code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data.extras import install_hint
from coid.data.types import DataError

_PY = "tag:yaml.org,2002:python/"
_NUMERIC = "biuf"  # dtype kinds a file may hold: no objects, strings or void records


def _yaml():
    try:
        import yaml
    except ImportError as e:
        raise DataError(f"reading OpenCOOD yaml needs the 'v2x' extra (no module {e.name!r}): "
                        f"{install_hint('v2x')}") from None
    return yaml


def _loader():
    yaml = _yaml()

    class NumpyTagLoader(yaml.SafeLoader):
        """SafeLoader plus the numpy tags above, built from bytes only."""

    def args_state(loader, node):
        if isinstance(node, yaml.MappingNode):
            d = loader.construct_mapping(node, deep=True)
            return list(d.get("args", [])), d.get("state")
        return loader.construct_sequence(node, deep=True), None

    def dtype(loader, node):
        args, state = args_state(loader, node)
        try:
            dt = np.dtype(str(args[0]))
        except (TypeError, IndexError) as e:
            raise DataError(f"numpy dtype tag with arguments {args!r} ({e})") from None
        if dt.kind not in _NUMERIC:
            raise DataError(f"numpy dtype {dt} is not numeric: refused")
        order = state[1] if isinstance(state, tuple) and len(state) > 1 else "|"
        return dt.newbyteorder(order) if order in "<>" else dt

    def scalar(loader, node):
        args, _ = args_state(loader, node)
        if len(args) != 2 or not isinstance(args[0], np.dtype) or not isinstance(args[1], bytes):
            raise DataError("numpy scalar tag: expected [dtype, binary]")
        if len(args[1]) != args[0].itemsize:
            raise DataError(f"numpy scalar tag: {len(args[1])} bytes for a {args[0]}")
        return np.frombuffer(args[1], args[0])[0].item()

    def reconstruct(loader, node):
        _, state = args_state(loader, node)
        if not isinstance(state, tuple) or len(state) != 5:
            raise DataError("numpy array tag: expected state (version, shape, dtype, fortran, "
                            "data)")
        _, shape, dt, fortran, data = state
        if not isinstance(dt, np.dtype) or not isinstance(data, bytes):
            raise DataError("numpy array tag: not a numeric array held as bytes")
        shape = tuple(int(s) for s in shape)
        if int(np.prod(shape)) * dt.itemsize != len(data):
            raise DataError(f"numpy array tag: {len(data)} bytes for shape {shape} of {dt}")
        arr = np.frombuffer(data, dt).reshape(shape, order="F" if fortran else "C")
        return arr.astype(dt.newbyteorder("="))

    def ndarray_name(loader, node):
        return "numpy.ndarray"  # only as _reconstruct's first argument, which is not used

    def pytuple(loader, node):
        return tuple(loader.construct_sequence(node, deep=True))

    for core in ("numpy.core", "numpy._core"):
        NumpyTagLoader.add_constructor(f"{_PY}object/apply:{core}.multiarray.scalar", scalar)
        NumpyTagLoader.add_constructor(f"{_PY}object/apply:{core}.multiarray._reconstruct",
                                       reconstruct)
    NumpyTagLoader.add_constructor(f"{_PY}object/apply:numpy.dtype", dtype)
    NumpyTagLoader.add_constructor(f"{_PY}name:numpy.ndarray", ndarray_name)
    NumpyTagLoader.add_constructor(f"{_PY}tuple", pytuple)
    return NumpyTagLoader


_LOADER = None


def load_yaml(path: str | Path) -> dict:
    """One OpenCOOD-family yaml file as a dict; a foreign, broken or unsafe file is one DataError
    naming the file."""
    global _LOADER
    yaml = _yaml()
    if _LOADER is None:
        _LOADER = _loader()
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            body = yaml.load(f, Loader=_LOADER)  # noqa: S506 - a SafeLoader subclass
    except DataError as e:
        raise DataError(f"{path}: {e}") from None
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise DataError(f"{path}: not readable OpenCOOD yaml ({first})") from None
    if not isinstance(body, dict):
        raise DataError(f"{path}: not an OpenCOOD frame file (a mapping at the top expected)")
    return body
