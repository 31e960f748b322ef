"""The pair-set format: CAD's flat NPZ layout, read and written, one file or a shard directory.

Layout (see the CAD data README): graph ``g`` owns object rows ``graph_ptr[g]:graph_ptr[g+1]``;
pair ``k`` is graph ``2k`` (vehicle a, CAD's s) and graph ``2k+1`` (vehicle b, CAD's t).

Required: ``graph_ptr`` [G+1], ``pos`` [N, 3].
Optional per object: ``x`` [N, d] (appearance features; absent or of width 0 for geometry-only
data, which every method but ``hog`` and the networks takes), ``pos_world``, ``pix``, ``label``,
``actor_id``, ``pos_world_clean``, ``box_size`` [N, 3] and ``box_yaw`` [N] (3D boxes: full
sizes l, w, h and the yaw about the frame's vertical axis, see ``types``; format version 2).
Optional per graph: ``graph_name``, ``gnss_pose`` [G, 4, 4], ``clean_pose`` [G, 4, 4],
``image_ref`` (path of the rendered frame, relative to the file), ``frame`` [G] (the sensor frame
of ``pos``, ``camera`` or ``lidar``; absent means ``camera``, as in every version-1 file).
Optional per pair: ``pair_id``, ``pair_run``. Scalar: ``format_version``, ``source``.
A directory holds shards and a ``manifest.json`` listing them in order.

Scenes of more than two agents: per graph ``scene_id`` [G] and ``agent_id`` [G] (a scene's graphs
consecutive, in agent-id order), each agent's graph stored once; the pairs are then every
unordered agent pair of each scene, the lower agent id as ``a``, scene by scene, and the
per-pair arrays have one row per such pair. Without them a file is two-agent scenes as above.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from coid.data.runs import select_runs
from coid.data.types import CLASS_NAMES, FEATURE_DIM, FRAMES, DataError, Observation, Pair

FORMAT_VERSION = 2  # 2: boxes and the frame tag; version-1 files load unchanged
MANIFEST = "manifest.json"
OBJECT_ARRAYS = ("x", "pos", "pos_world", "pix", "label", "actor_id", "pos_world_clean",
                 "box_size", "box_yaw")
GRAPH_ARRAYS = ("graph_name", "gnss_pose", "clean_pose", "image_ref", "frame", "scene_id",
                "agent_id")
PAIR_ARRAYS = ("pair_id", "pair_run")
FINITE_ARRAYS = ("pos", "pos_world", "x", "pix", "pos_world_clean", "actor_id", "box_size",
                 "box_yaw")
UNKNOWN_LABEL = -1  # a detection without a class (the authors' importer writes it)


def _npz_shapes(path: Path) -> dict[str, tuple]:
    """Array shapes from the NPZ member headers, without decompressing the data."""
    shapes = {}
    with zipfile.ZipFile(path) as zf:
        for name in zf.namelist():
            if not name.endswith(".npy"):
                continue
            with zf.open(name) as f:
                major, _ = np.lib.format.read_magic(f)
                read = (np.lib.format.read_array_header_1_0 if major == 1
                        else np.lib.format.read_array_header_2_0)
                shape, _, _ = read(f)
            shapes[name[:-4]] = shape
    return shapes


class PairSet:
    """Pairs held as flat arrays; ``pairs()`` yields ``Pair`` views without copying.

    Args:
        arrays: name -> array in the layout above (arrays are loaded only when first used).
        source: where the data came from, for messages.
        feature_dim: the expected feature width, or None to accept any.
    """

    def __init__(self, arrays, source: str = "<memory>", feature_dim: int | None = FEATURE_DIM,
                 shapes: dict | None = None):
        self._arrays = arrays
        self._cache: dict[str, np.ndarray] = {}
        self.source = source
        self.shapes = shapes if shapes is not None else {k: np.shape(arrays[k]) for k in arrays}
        self._validate_layout(feature_dim)
        for name in ("pos", "pos_world"):  # small: check them now, not mid-evaluation
            if self.has(name):
                self.array(name)
        self.index = np.arange(self.n_pairs_total)

    # -- loading and checks ------------------------------------------------------------------
    def _fail(self, problem: str):
        raise DataError(f"{self.source}: {problem}")

    def has(self, name: str) -> bool:
        return name in self.shapes

    def array(self, name: str) -> np.ndarray:
        if name not in self._cache:
            if name not in self.shapes:
                self._fail(f"has no array '{name}'")
            try:
                a = np.asarray(self._arrays[name])
            except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
                self._fail(f"array '{name}' cannot be read ({e})")
            if name in FINITE_ARRAYS and a.dtype.kind == "f" and not np.isfinite(a).all():
                bad = int(np.argwhere(~np.isfinite(a).reshape(len(a), -1).all(1))[0, 0])
                self._fail(f"array '{name}' holds NaN or infinite values (first at row {bad})")
            self._cache[name] = a
        return self._cache[name]

    def _validate_layout(self, feature_dim):
        for name in ("graph_ptr", "pos"):
            if name not in self.shapes:
                self._fail(f"missing array '{name}': not a coid/CAD pair file")
        (g1,) = self.shapes["graph_ptr"]
        n_graphs = g1 - 1
        scenes = self.has("scene_id") or self.has("agent_id")
        if n_graphs < 0 or (n_graphs % 2 and not scenes):
            self._fail(f"graph_ptr has {g1} entries: expected 2 graphs per pair, plus one")
        ptr = self.array("graph_ptr")
        if ptr.dtype.kind not in "iu":
            self._fail(f"graph_ptr holds {ptr.dtype} values: expected integer row offsets")
        n = self.shapes["pos"][0]
        if n_graphs and (ptr[0] != 0 or ptr[-1] != n or (np.diff(ptr) < 0).any()):
            self._fail(f"graph_ptr does not partition the {n} object rows")
        for name in OBJECT_ARRAYS:
            if name in self.shapes and self.shapes[name][0] != n:
                self._fail(f"array '{name}' has {self.shapes[name][0]} rows, 'pos' has {n}")
        for name, width in (("pos", 3), ("pos_world", 3), ("pix", 2), ("pos_world_clean", 3),
                            ("box_size", 3)):
            if name in self.shapes and tuple(self.shapes[name][1:]) != (width,):
                self._fail(f"array '{name}' has shape {self.shapes[name]}, expected [N, {width}]")
        if "box_yaw" in self.shapes and len(self.shapes["box_yaw"]) != 1:
            self._fail(f"array 'box_yaw' has shape {self.shapes['box_yaw']}, expected [N]")
        if self.has("box_size") != self.has("box_yaw"):
            self._fail("has one of 'box_size' and 'box_yaw' without the other")
        xs = self.shapes.get("x", (n, 0))
        if len(xs) != 2:
            self._fail(f"features 'x' have shape {xs}, expected [N, d]")
        if feature_dim is not None and xs[1] not in (feature_dim, 0):
            self._fail(f"features 'x' are {xs[1]} wide, expected {feature_dim}")
        for name in GRAPH_ARRAYS:
            if name in self.shapes and self.shapes[name][0] != n_graphs:
                self._fail(f"array '{name}' has {self.shapes[name][0]} rows for {n_graphs} graphs")
        self.pair_graphs = self._scene_pairs(n_graphs) if scenes else \
            np.arange(n_graphs, dtype=np.int64).reshape(-1, 2)
        for name in PAIR_ARRAYS:
            if name in self.shapes and self.shapes[name][0] != len(self.pair_graphs):
                self._fail(f"array '{name}' has {self.shapes[name][0]} rows "
                           f"for {len(self.pair_graphs)} pairs")

        self._validate_objects()

    def _scene_pairs(self, n_graphs: int) -> np.ndarray:
        """[P, 2] the graphs of every unordered agent pair of each scene, lower agent first."""
        if not (self.has("scene_id") and self.has("agent_id")):
            self._fail("has one of 'scene_id' and 'agent_id' without the other")
        scene, agent = self.array("scene_id"), self.array("agent_id")
        starts = np.flatnonzero(np.r_[True, scene[1:] != scene[:-1]]) if n_graphs else []
        ends = np.r_[starts[1:], n_graphs] if n_graphs else []
        if len(np.unique(scene)) != len(starts):
            self._fail("a scene's graphs ('scene_id') are not consecutive")
        out = []
        for s, e in zip(starts, ends, strict=True):
            if (np.diff(agent[s:e]) <= 0).any():
                self._fail(f"scene {scene[s]}: 'agent_id' not strictly increasing")
            out.extend((i, j) for i in range(s, e) for j in range(i + 1, e))
        return np.array(out, np.int64).reshape(-1, 2)

    def _validate_objects(self):
        """Classes among the known ones; frames known; box sizes not negative; actor ids whole
        numbers, unique within each graph (a repeated id would make a wrong ground truth)."""
        if self.has("frame"):
            bad = np.setdiff1d(self.array("frame").astype(str), FRAMES)
            if len(bad):
                self._fail(f"array 'frame' holds {bad[:3].tolist()}, expected {', '.join(FRAMES)}")
        if self.has("box_size") and (self.array("box_size") < 0).any():
            self._fail("array 'box_size' holds negative sizes")
        if self.has("label"):
            bad = np.setdiff1d(self.array("label"), [*CLASS_NAMES, UNKNOWN_LABEL])
            if len(bad):
                known = ", ".join(f"{k} ({v})" for k, v in CLASS_NAMES.items())
                self._fail(f"array 'label' holds classes {bad[:5].tolist()} outside the known "
                           f"ones: {known}, or {UNKNOWN_LABEL} for none")
        if not self.has("actor_id"):
            return
        ids = self.array("actor_id")
        if ids.dtype.kind == "f" and (ids != np.round(ids)).any():
            self._fail("array 'actor_id' holds values that are not whole numbers")
        ptr = self.array("graph_ptr")
        graph = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))
        order = np.lexsort((ids, graph))
        same = (graph[order][1:] == graph[order][:-1]) & (ids[order][1:] == ids[order][:-1])
        if same.any():
            g = int(graph[order][1:][same][0])
            name = f" ('{self.array('graph_name')[g]}')" if self.has("graph_name") else ""
            self._fail(f"graph {g}{name} (pair {g // 2}) repeats actor id "
                       f"{ids[order][1:][same][0].item()}: ids must be unique within a graph")

    # -- pairs ------------------------------------------------------------------------------
    @property
    def n_pairs_total(self) -> int:
        return len(self.pair_graphs)

    @property
    def multi_agent(self) -> bool:
        """Whether the file stores scenes of agents (``scene_id``), not two-graph pairs."""
        return self.has("scene_id")

    def pair_scenes(self) -> np.ndarray:
        """[P] the scene of every pair of the file (a two-agent file: the pair's index)."""
        if not self.multi_agent:
            return np.arange(self.n_pairs_total)
        return self.array("scene_id")[self.pair_graphs[:, 0]]

    def graph_agents(self) -> np.ndarray:
        """[G] the agent id of every graph (a two-agent file: 0 for a, 1 for b)."""
        if not self.multi_agent:
            return np.tile([0, 1], self.n_pairs_total)
        return self.array("agent_id")

    def scenes(self):
        """Each scene of the selected pairs as (scene id, run, [Observation per agent], agent
        ids), the agents in id order; ``pairs()`` yields the same scenes' agent pairs."""
        graphs = self.pair_graphs[self.index]
        scene_of = self.pair_scenes()[self.index]
        agents, runs = self.graph_agents(), self.pair_runs()[self.index]
        for s in dict.fromkeys(scene_of.tolist()):
            mine = scene_of == s
            g = np.unique(graphs[mine])
            yield s, str(runs[mine][0]), [self.observation(int(k)) for k in g], agents[g]

    def __len__(self) -> int:
        return len(self.index)

    def pair_runs(self) -> np.ndarray:
        """[P] run id of every pair of the file (CAD: from ``<run>_<frame>`` in graph_name)."""
        if "_runs" not in self._cache:
            if self.has("pair_run"):
                runs = self.array("pair_run").astype(str)
            elif self.has("graph_name"):
                names = self.array("graph_name")[self.pair_graphs[:, 0]].astype(str)
                runs = np.array([n.rsplit("/", 1)[-1].split("_")[0] for n in names])
            else:
                runs = np.full(self.n_pairs_total, "0")
            self._cache["_runs"] = runs
        return self._cache["_runs"]

    def runs(self) -> list[str]:
        return sorted(set(self.pair_runs()[self.index]))

    def select(self, runs: str | None) -> PairSet:
        """A view holding only the pairs of the runs that ``runs`` names (``069-083,085``)."""
        if runs is None:
            return self
        chosen = select_runs(self.pair_runs()[self.index], runs)
        keep = self.index[np.isin(self.pair_runs()[self.index], sorted(chosen))]
        if len(keep) == 0:
            self._fail(f"runs '{runs}' select no pair (runs here: {_run_summary(self.runs())})")
        view = object.__new__(type(self))
        view.__dict__.update(self.__dict__)
        view.index = keep
        return view

    def observation(self, g: int) -> Observation:
        ptr = self.array("graph_ptr")
        s = slice(int(ptr[g]), int(ptr[g + 1]))

        def rows(name):
            return self.array(name)[s] if self.has(name) else None

        def graph(name):
            return self.array(name)[g] if self.has(name) else None

        meta = {"source": self.source}
        if self.has("graph_name"):
            meta["name"] = str(self.array("graph_name")[g])
        if self.has("image_ref"):
            meta["image"] = str(self.array("image_ref")[g])
        if self.multi_agent:
            meta["scene_id"] = int(self.array("scene_id")[g])
            meta["agent_id"] = int(self.array("agent_id")[g])
        return Observation(
            features=self.array("x")[s] if self.has("x") else np.zeros((s.stop - s.start, 0)),
            pos=self.array("pos")[s], pos_world=rows("pos_world"),
            pix=rows("pix"), label=rows("label"), object_id=rows("actor_id"),
            gnss_pose=graph("gnss_pose"), clean_pose=graph("clean_pose"),
            pos_world_clean=rows("pos_world_clean"), meta=meta, box_size=rows("box_size"),
            box_yaw=rows("box_yaw"), frame=str(graph("frame")) if self.has("frame") else "camera")

    def pair(self, k: int) -> Pair:
        """Pair ``k`` of the file (not of this view)."""
        pid = int(self.array("pair_id")[k]) if self.has("pair_id") else k
        ga, gb = (int(g) for g in self.pair_graphs[k])
        name = str(self.array("graph_name")[ga]) if self.has("graph_name") else ""
        frame = name.rsplit("/", 1)[-1].partition("_")[2]
        return Pair(self.observation(ga), self.observation(gb), pid,
                    str(self.pair_runs()[k]), frame)

    def pairs(self):
        for k in self.index:
            yield self.pair(int(k))

    def graph_sizes(self) -> np.ndarray:
        """[P, 2] object counts of the two graphs of every selected pair."""
        return np.diff(self.array("graph_ptr"))[self.pair_graphs[self.index]]

    def pair_images(self, k: int) -> tuple[Path | None, Path | None]:
        """The rendered frames of pair ``k``'s two views (a global pair index), each None where
        the data stores none or the file is missing."""
        paths = tuple(self.image_path(int(g)) for g in self.pair_graphs[k])
        return tuple(p if p is not None and p.exists() else None for p in paths)

    def position_of(self, pair_id: int) -> int:
        """The global index of the pair with id ``pair_id``."""
        ids = self.array("pair_id") if self.has("pair_id") else np.arange(self.n_pairs_total)
        hit = np.flatnonzero(ids == pair_id)
        if len(hit) == 0:
            self._fail(f"no pair with id {pair_id} (ids {ids.min()}..{ids.max()})")
        return int(hit[0])

    def image_path(self, g: int) -> Path | None:
        """The rendered frame of graph ``g`` (a global graph index), or None where the data
        stores none. ``image_ref`` is relative to the shard file that holds the graph."""
        if not self.has("image_ref"):
            return None
        ref = str(self.array("image_ref")[g])
        data = Path(self.source)
        base = data if data.is_file() else _shard_of(data, g)
        return (base.parent / ref).resolve()


def runs_text(runs: list[str]) -> str:
    """A short text of run names, for summaries: all of them up to six, else the first and last."""
    return ",".join(runs) if len(runs) <= 6 else f"{runs[0]}..{runs[-1]} ({len(runs)} runs)"


def _run_summary(runs: list[str]) -> str:
    return ", ".join(runs) if len(runs) <= 12 else f"{runs[0]} .. {runs[-1]} ({len(runs)} runs)"


def _shard_of(directory: Path, g: int) -> Path:
    """The shard file of a directory that holds global graph ``g``."""
    shards = json.loads((directory / MANIFEST).read_text())["shards"]
    counts = [load(directory / s).n_pairs_total * 2 for s in shards]
    k = int(np.searchsorted(np.cumsum(counts), g, side="right"))
    return directory / shards[k]


def load(path: str | os.PathLike, feature_dim: int | None = FEATURE_DIM) -> PairSet:
    """Open one ``.npz`` pair file or a directory of shards with a manifest."""
    path = Path(path)
    if path.is_dir():
        return _load_dir(path, feature_dim)
    if not path.exists():
        raise DataError(f"{path}: no such file or directory")
    try:
        shapes = _npz_shapes(path)
        arrays = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
        why = f"{type(e).__name__}: {e}"
        raise DataError(f"{path}: not a readable .npz pair file ({why})") from None
    return _nonempty(PairSet(arrays, str(path), feature_dim, shapes))


def _nonempty(ps: PairSet) -> PairSet:
    if ps.n_pairs_total == 0:
        raise DataError(f"{ps.source}: holds no pair")
    return ps


def _load_dir(path: Path, feature_dim) -> PairSet:
    mf = path / MANIFEST
    if not mf.exists():
        raise DataError(f"{path}: a data directory needs a {MANIFEST} listing its shards")
    try:
        shards = json.loads(mf.read_text())["shards"]
    except (ValueError, KeyError, TypeError) as e:
        raise DataError(f"{mf}: not a shard manifest ({e})") from None
    if not isinstance(shards, list) or not all(isinstance(s, str) and s for s in shards):
        raise DataError(f"{mf}: 'shards' must be a list of file names")
    if not shards:
        raise DataError(f"{mf}: lists no shard")
    repeated = sorted({s for s in shards if shards.count(s) > 1})
    if repeated:
        raise DataError(f"{mf}: lists shard {repeated[0]!r} more than once")
    from coid.data.shards import ShardedPairSet  # streams: one shard in memory at a time

    return _nonempty(ShardedPairSet(path, [path / s for s in shards], feature_dim))


def concat(parts: list[PairSet], source: str, feature_dim=FEATURE_DIM) -> PairSet:
    """One pair set of several, in order (only the selected pairs of each)."""
    arrays = [to_arrays(p) for p in parts]
    if any("frame" in a for a in arrays):  # an untagged part is camera-frame, not dropped
        for a in arrays:
            a.setdefault("frame", np.full(len(a["graph_ptr"]) - 1, "camera"))
    names = set.intersection(*(set(a) for a in arrays))
    out = {}
    for name in names:
        if name == "graph_ptr":
            ptrs, off = [np.zeros(1, np.int64)], 0
            for a in arrays:
                ptrs.append(a["graph_ptr"][1:] + off)
                off += a["graph_ptr"][-1]
            out[name] = np.concatenate(ptrs)
        elif np.ndim(arrays[0][name]) == 0:
            out[name] = arrays[0][name]
        else:
            out[name] = np.concatenate([a[name] for a in arrays])
    return PairSet(out, source, feature_dim)


def to_arrays(ps: PairSet) -> dict[str, np.ndarray]:
    """The selected pairs of ``ps`` as a dict of flat arrays in the layout above."""
    ptr = ps.array("graph_ptr")
    # a scene set is selected by whole runs, so whole scenes: each graph once
    graphs = np.unique(ps.pair_graphs[ps.index]) if ps.multi_agent else \
        ps.pair_graphs[ps.index].reshape(-1)
    sizes = ptr[graphs + 1] - ptr[graphs]
    rows = np.concatenate([np.arange(ptr[g], ptr[g + 1]) for g in graphs]) if len(graphs) else \
        np.zeros(0, np.int64)
    out = {"graph_ptr": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)}
    for name in ps.shapes:
        if name == "graph_ptr":
            continue
        a = ps.array(name)
        if name in OBJECT_ARRAYS:
            out[name] = a[rows]
        elif name in GRAPH_ARRAYS:
            out[name] = a[graphs]
        elif name in PAIR_ARRAYS:
            out[name] = a[ps.index]
        else:
            out[name] = a
    if "pair_run" not in out:
        out["pair_run"] = ps.pair_runs()[ps.index]
    return out


def save(path: str | os.PathLike, arrays: dict[str, np.ndarray], compress: bool = True) -> None:
    """Write arrays in the layout above, atomically: the final name appears only when complete."""
    path = Path(path)
    arrays = dict(arrays)
    arrays.setdefault("format_version", np.int64(FORMAT_VERSION))
    PairSet(arrays, str(path), feature_dim=None)  # refuse to write what could not be read back
    tmp = path.with_name(path.name + ".partial")
    with open(tmp, "wb") as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)
    os.replace(tmp, path)


def write_manifest(directory: str | os.PathLike, shards: list[str], extra: dict | None = None):
    directory = Path(directory)
    body = {"format": "coid-pairs", "format_version": FORMAT_VERSION, "shards": shards}
    body.update(extra or {})
    tmp = directory / (MANIFEST + ".partial")
    tmp.write_text(json.dumps(body, indent=1))
    os.replace(tmp, directory / MANIFEST)


def from_scenes(scenes: list[tuple[int, str, str, list[Observation]]]) -> dict[str, np.ndarray]:
    """Flat arrays of scenes of agents, each ``(scene_id, run, frame, [Observation per agent])``,
    agent ids 0.. in list order: each graph once, with ``scene_id`` and ``agent_id``."""
    pairs = [Pair(obs[0], obs[1], -1, run, frame) for _, run, frame, obs in scenes]
    out = from_pairs(pairs, [o for *_, obs in scenes for o in obs])
    out["scene_id"] = np.array([s for s, *_, obs in scenes for _ in obs], np.int64)
    out["agent_id"] = np.array([k for *_, obs in scenes for k in range(len(obs))], np.int64)
    out["graph_name"] = np.array([f"{run}_{frame}" for _, run, frame, obs in scenes
                                  for _ in obs])
    n_pairs = [len(obs) * (len(obs) - 1) // 2 for *_, obs in scenes]
    out["pair_run"] = np.repeat([run for _, run, _, _ in scenes], n_pairs)
    out["pair_id"] = np.concatenate([s * 10 + np.arange(k) for (s, *_), k
                                     in zip(scenes, n_pairs, strict=True)]).astype(np.int64)
    return out


def from_pairs(pairs: list[Pair], obs: list[Observation] | None = None) -> dict[str, np.ndarray]:
    """Flat arrays of a list of pairs (the inverse of ``PairSet.pairs``); ``obs`` the graphs in
    their stored order where they are not each pair's a and b (``from_scenes``)."""
    obs = [o for p in pairs for o in (p.a, p.b)] if obs is None else obs
    out = {"graph_ptr": np.concatenate([[0], np.cumsum([len(o) for o in obs])]).astype(np.int64),
           "x": np.concatenate([o.features for o in obs]).astype(np.float16),
           "pos": np.concatenate([o.pos for o in obs]).astype(np.float32),
           "pair_id": np.array([p.pair_id for p in pairs], np.int64),
           "pair_run": np.array([p.run for p in pairs]),
           "graph_name": np.array([f"{p.run}_{p.frame}" for p in pairs for _ in (0, 1)])}
    optional = {"pos_world": ("pos_world", np.float32), "pix": ("pix", np.float32),
                "label": ("label", np.int16), "actor_id": ("object_id", np.int64),
                "pos_world_clean": ("pos_world_clean", np.float32),
                "box_size": ("box_size", np.float32), "box_yaw": ("box_yaw", np.float32)}
    for name, (attr, dtype) in optional.items():
        if all(getattr(o, attr) is not None for o in obs):
            out[name] = np.concatenate([getattr(o, attr) for o in obs]).astype(dtype)
    for name in ("gnss_pose", "clean_pose"):
        if all(getattr(o, name) is not None for o in obs):
            out[name] = np.stack([getattr(o, name) for o in obs]).astype(np.float64)
    if all("image" in o.meta for o in obs):
        out["image_ref"] = np.array([o.meta["image"] for o in obs])
    if any(o.frame != "camera" for o in obs):
        out["frame"] = np.array([o.frame for o in obs])
    return out
