"""Dataset generation: episodes (runs) of SUMO traffic rendered from two connected vehicles, into
coid's pair format, one shard per episode.

Layout of an output directory::

    DIR/config.json           the settings; a resume must use the same ones
    DIR/train/0007.npz ...    one shard per run (episode); DIR/val/, DIR/test/ likewise
    DIR/train/manifest.json   per split (load DIR/train to get the training pairs)
    DIR/manifest.json         all shards
    DIR/images/<run>/...      rendered frames (--save-images)
    DIR/opencood/<run>/<cav_id>/<timestamp>.yaml   the same pairs in OpenCOOD's form
                              (--format opencood; ``coid import-opencood DIR/opencood`` reads it)

Every shard depends only on (seed, shard index), so shards can be generated in any order, by
any number of processes or cluster jobs; a shard file appears under its final name only when
complete (``coid.data.npz.save`` writes ``.partial`` then renames), so a killed run resumes by
generating the shards that are missing. Splits are by whole run, never by frame.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from coid.data import npz
from coid.data.progress import disabled_by_env
from coid.data.types import DataError, Pair

log = logging.getLogger("coid")
SPLITS = ("train", "val", "test")
# the paper's split: 60,260 / 3,747 / 5,462 pairs
SPLIT_SHARES = (60260 / 69469, 3747 / 69469, 5462 / 69469)


@dataclass
class SimConfig:
    scenarios: list[str] = field(default_factory=lambda: ["cross", "tee", "offset", "avenue",
                                                          "roundabout"])
    pairs: int = 1000
    pairs_per_run: int = 100
    seed: int = 0
    frame_stride: int = 5  # record every 5th 0.1 s step (2 Hz) while the CAVs meet
    warmup_s: float = 60.0
    record_radius: float = 50.0  # m from the junction centre
    min_objects: int = 5  # per view (CAD's smallest graph has 5)
    min_covisible: int = 3  # per pair (CAD's smallest has 3)
    parked_density: float = 0.10
    demand: dict = field(default_factory=dict)  # coid.sim.traffic.Demand fields to change
    save_images: bool = False
    sensor: dict = field(default_factory=dict)  # SensorConfig fields that differ from defaults
    format: str = "coid"  # "opencood": the shards, and each run as an OpenCOOD scenario too
    # connected agents per scene; above 2, `pairs` and `pairs_per_run` count scenes (frames)
    agents: int = 2

    def to_json(self) -> dict:
        body = asdict(self)
        if body["format"] == "coid":  # the configs written before the option was there
            body.pop("format")
        if self.agents == 2:  # the config.json of two-agent sets, as before agents existed
            body.pop("agents")
        return body


@dataclass
class ShardSpec:
    index: int
    run: str
    scenario: str
    n_pairs: int
    split: str

    @property
    def relpath(self) -> str:
        return f"{self.split}/{self.run}.npz"


def plan(cfg: SimConfig) -> list[ShardSpec]:
    """The shards of a dataset: scenarios in turn, the split drawn by run from the seed."""
    n = max(1, math.ceil(cfg.pairs / cfg.pairs_per_run))
    sizes = [cfg.pairs_per_run] * (n - 1) + [cfg.pairs - cfg.pairs_per_run * (n - 1)]
    n_val = round(n * SPLIT_SHARES[1]) if n >= 10 else int(n >= 3)
    n_test = round(n * SPLIT_SHARES[2]) if n >= 10 else int(n >= 3)
    order = np.random.default_rng([cfg.seed, 999]).permutation(n)
    split = {int(i): "train" for i in order}
    for i in order[:n_val]:
        split[int(i)] = "val"
    for i in order[n_val:n_val + n_test]:
        split[int(i)] = "test"
    return [ShardSpec(i, f"{i:04d}", cfg.scenarios[i % len(cfg.scenarios)], sizes[i], split[i])
            for i in range(n)]


# -- one episode ----------------------------------------------------------------------------------
HEIGHTS = {"car": 1.6, "van": 2.1, "truck": 3.6, "bus": 3.1, "motorcycle": 1.9, "person": 1.8}


def _corners(kind: str, x: float, y: float, yaw: float) -> np.ndarray:
    from coid.sim.meshes import KINDS

    _, length, width = KINDS[kind]
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for dx in (-length / 2, length / 2):
        for dy in (-width / 2, width / 2):
            for z in (0.0, HEIGHTS[kind]):
                pts.append((x + c * dx - s * dy, y + s * dx + c * dy, z))
    return np.array(pts)


def _box(kind: str, yaw: float) -> np.ndarray:
    """[4] the true 3D box of a road user: SUMO's length and width of its kind, its height, and
    its world heading."""
    from coid.sim.meshes import KINDS

    _, length, width = KINDS[kind]
    return np.array([length, width, HEIGHTS[kind], yaw])


class Episode:
    """One run: a scenario's street, its traffic, and the pairs the two CAVs observe."""

    def __init__(self, spec: ShardSpec, cfg: SimConfig):
        from coid.sim import meshes as M
        from coid.sim import scenes
        from coid.sim.sensor import ObjectInfo, SensorConfig, mesh_extent
        from coid.sim.street import build_street
        from coid.sim.traffic import CAPACITY, Demand, Traffic

        self.spec, self.cfg = spec, cfg
        self.rng = np.random.default_rng([cfg.seed, spec.index])
        self.sensor = SensorConfig(**cfg.sensor)
        self.layout = scenes.layout(spec.scenario)
        # the scenes that take less traffic (a one-lane ring or stem) get more parked cars, so
        # that their views hold CAD's 5 objects or more as often as the others'
        street = build_street(self.layout, self.rng,
                              cfg.parked_density / CAPACITY.get(spec.scenario, 1.0))
        parts, inst = [street.scenery], [np.zeros(len(street.scenery.f), np.int64)]
        self.static_objects = {}
        for i, p in enumerate(street.parked):
            oid = i + 1  # static objects: ids 1.., road users: 1000..
            v = p.mesh.placed(p.x, p.y, p.yaw)
            parts.append(M.Mesh(v, p.mesh.f, p.mesh.c))
            inst.append(np.full(len(p.mesh.f), oid))
            self.static_objects[oid] = ObjectInfo(M.KINDS[p.kind][0],
                                                  _corners(p.kind, p.x, p.y, p.yaw),
                                                  mesh_extent(v), _box(p.kind, p.yaw))
        self.static = M.Mesh.concat(parts)
        self.static_inst = np.concatenate(inst)
        self.traffic = Traffic(self.layout, int(self.rng.integers(2**31)), self.rng,
                               Demand(**cfg.demand))
        self.ids: dict[str, int] = {}
        self.meshes: dict[str, M.Mesh] = {}
        self.render_s = 0.0
        self.rays = 0
        self.rejected = 0
        self.early_rejected = 0  # of those, rejected on the coarse candidates alone
        self.reasons: list[tuple] = []
        self.scenes: list[tuple] = []  # more than two agents: (scene id, run, frame, [obs])

    def _reason(self, ids: list[set]) -> None:
        self.reasons.append((len(ids[0]), len(ids[1]), len(ids[0] & ids[1])) if len(ids) == 2
                            else tuple(len(s) for s in ids))

    def _frame(self):
        from coid.sim import meshes as M
        from coid.sim.render import Frame
        from coid.sim.sensor import ObjectInfo, mesh_extent

        parts, inst = [self.static], [self.static_inst]
        objects = dict(self.static_objects)
        for a in self.traffic.actors():
            if a.sumo_id not in self.ids:
                self.ids[a.sumo_id] = 1000 + len(self.ids)
                self.meshes[a.sumo_id] = M.vehicle(a.kind, self.rng)
            oid, mesh = self.ids[a.sumo_id], self.meshes[a.sumo_id]
            v = mesh.placed(a.x, a.y, a.yaw)
            parts.append(M.Mesh(v, mesh.f, mesh.c))
            inst.append(np.full(len(mesh.f), oid))
            objects[oid] = ObjectInfo(M.KINDS[a.kind][0], _corners(a.kind, a.x, a.y, a.yaw),
                                      mesh_extent(v), _box(a.kind, a.yaw))
        return Frame(M.Mesh.concat(parts), np.concatenate(inst), threads=1), objects

    def _pose(self, vid: str) -> np.ndarray:
        from coid.sim.render import camera_pose

        x, y, yaw = self.traffic.front(vid)
        # on a mast just ahead of the bumper: no ray can hit the own vehicle
        return camera_pose(x + 0.1 * math.cos(yaw), y + 0.1 * math.sin(yaw), yaw,
                           self.sensor.mount_height)

    def _fails(self, ids: list[set]) -> bool:
        """Whether a scene with these object ids per view fails the dataset's filter: every view
        holds ``min_objects``, and each shares ``min_covisible`` with at least one other (of two
        views: with the other)."""
        if min(len(s) for s in ids) < self.cfg.min_objects:
            return True
        return any(max(len(s & t) for j, t in enumerate(ids) if j != i) < self.cfg.min_covisible
                   for i, s in enumerate(ids))

    def _meeting(self, vid: str) -> bool:
        x, y, yaw = self.traffic.front(vid)
        d = np.array(self.layout.centre) - (x, y)
        along = d @ (math.cos(yaw), math.sin(yaw))
        return bool(np.hypot(*d) < self.cfg.record_radius and along > -5.0)

    def pairs(self, out_dir: Path | None = None, on_pair=None) -> list[Pair]:
        from coid.sim.sensor import add_boxes, candidates, detect, observe_detections
        from coid.sim.traffic import Demand, Traffic

        cfg, tr = self.cfg, self.traffic
        tr.warm_up(cfg.warmup_s)
        out: list[Pair] = []
        dry, restarts = 0, 0
        while len(out) < self.spec.n_pairs:
            # traffic stuck (a jam) or too sparse: the same street, fresh traffic; more agents
            # need more encounters before all of them meet in view of each other
            if dry >= (15 if cfg.agents == 2 else 40):
                restarts += 1
                if restarts > 3:
                    raise RuntimeError(f"run {self.spec.run} ({self.spec.scenario}): only "
                                       f"{len(out)} of {self.spec.n_pairs} pairs; lower "
                                       "--min-objects/--min-covisible")
                tr.close()
                tr = self.traffic = Traffic(self.layout, int(self.rng.integers(2**31)), self.rng,
                                            Demand(**cfg.demand))
                tr.warm_up(cfg.warmup_s)
                dry = 0
            n_before = len(out)
            dry += 1
            cavs = tr.add_cavs(cfg.agents)
            met, seen = False, set()
            for step in range(3000):  # at most 5 min per encounter
                tr.step()
                alive = {v for v in cavs if tr.alive(v)}
                seen |= alive
                if len(alive) < len(cavs):
                    if seen - alive or step > 600:
                        break  # one has left the map (or never got in): next encounter
                    continue  # still waiting to be inserted
                if step % cfg.frame_stride:
                    continue
                both = all(self._meeting(v) for v in cavs)
                if met and not both:
                    break  # one of them has gone through the junction
                if not both:
                    continue
                met = True
                t0 = time.perf_counter()
                frame, objects = self._frame()
                pid = self.spec.index * cfg.pairs_per_run + len(out)
                name = f"{int(round(tr.t.simulation.getTime() * 10)):05d}"
                poses = [self._pose(v) for v in cavs]
                # the coarse candidates bound the detections: a frame they already fail is
                # skipped before the finer rays and the detector's random draws
                cands = [candidates(frame, p, objects, self.sensor) for p in poses]
                ids = [{oid for oid, _ in cs} for cs in cands]
                if self._fails(ids):
                    self.render_s += time.perf_counter() - t0
                    self.rays += frame.rays_cast
                    self.rejected += 1
                    self.early_rejected += 1
                    self._reason(ids)
                    continue
                dets = [detect(frame, p, objects, self.sensor, self.rng, cs)
                        for p, cs in zip(poses, cands, strict=True)]
                ids = [{d.oid for d in ds} for ds in dets]
                if self._fails(ids):
                    self.render_s += time.perf_counter() - t0
                    self.rays += frame.rays_cast
                    self.rejected += 1
                    self._reason(ids)
                    continue  # filtered before the crops are cast: rejected frames cost less
                obs = [observe_detections(frame, p, ds, self.sensor, self.rng, {"cav": v})
                       for p, ds, v in zip(poses, dets, cavs, strict=False)]
                for side, (o, p) in enumerate(zip(obs, poses, strict=True)):
                    # an RNG of its own: the boxes leave every other draw as it was
                    add_boxes(o, objects, p, self.sensor,
                              np.random.default_rng([cfg.seed, self.spec.index, pid, side]))
                self.render_s += time.perf_counter() - t0
                self.rays += frame.rays_cast
                pair = Pair(obs[0], obs[1], pid, self.spec.run, name)
                if cfg.agents > 2:
                    self.scenes.append((pid, self.spec.run, name, obs))
                if cfg.save_images and out_dir is not None:
                    self._save_images(frame, pair, out_dir)
                out.append(pair)
                if on_pair:
                    on_pair()
                if len(out) >= self.spec.n_pairs:
                    break
            if len(out) > n_before:
                dry = 0
            for v in cavs:
                if tr.alive(v):
                    tr.t.vehicle.remove(v)  # a fresh encounter next: no pair twice in one place
        tr.close()
        return out

    def _save_images(self, frame, pair: Pair, out_dir: Path):
        from PIL import Image

        from coid.sim.render import render_full

        folder = out_dir / "images" / pair.run
        folder.mkdir(parents=True, exist_ok=True)
        for side, obs in (("a", pair.a), ("b", pair.b)):
            img = render_full(frame, obs.clean_pose, self.sensor.camera, self.rng)
            path = folder / f"{pair.frame}_{side}.png"
            tmp = path.with_name(path.stem + ".partial.png")
            Image.fromarray(img["rgb"]).save(tmp)
            tmp.replace(path)
            obs.meta["image"] = f"../images/{pair.run}/{path.name}"


def run_shard(spec: ShardSpec, cfg: SimConfig, out: Path, queue=None) -> dict:
    """Generate and write one shard; returns timing figures."""
    t0, c0 = time.perf_counter(), time.process_time()
    _test_crash(spec, out)
    ep = Episode(spec, cfg)
    pairs = ep.pairs(out, on_pair=(lambda: queue.put(1)) if queue is not None else None)
    if cfg.format == "opencood":  # before the shard: a shard on disk means its run is written
        from coid.data.opencood_write import write_opencood

        # every agent of a scene, through all of its agent pairs (a CAV's file is the same in each)
        write_opencood(pairs if cfg.agents == 2 else
                       [Pair(o[i], o[j], pid, run, frame) for pid, run, frame, o in ep.scenes
                        for i in range(len(o)) for j in range(i + 1, len(o))], out / "opencood")
    arrays = npz.from_scenes(ep.scenes) if cfg.agents > 2 else npz.from_pairs(pairs)
    arrays["source"] = np.array(f"coid.sim {spec.scenario}")
    path = out / spec.relpath
    path.parent.mkdir(parents=True, exist_ok=True)
    npz.save(path, arrays)
    return {"run": spec.run, "pairs": len(pairs), "seconds": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
            "render_s": ep.render_s, "rays": ep.rays,
            "rejected_frames": ep.rejected, "rejected_coarse": ep.early_rejected}


def _test_crash(spec: ShardSpec, out: Path) -> None:
    """Test hook: ``COID_TEST_CRASH_SHARD=k`` kills the process that starts shard k, once (a
    marker file beside the shards remembers it), as a crashed worker would die."""
    if os.environ.get("COID_TEST_CRASH_SHARD") != str(spec.index):
        return
    marker = out / f".crashed-{spec.index}"
    if not marker.exists():
        marker.write_text("killed once by COID_TEST_CRASH_SHARD\n")
        os._exit(1)


def _done(out: Path, spec: ShardSpec) -> bool:
    path = out / spec.relpath
    if not path.exists():
        return False
    try:
        ps = npz.load(path)
        return len(np.unique(ps.pair_scenes())) == spec.n_pairs
    except Exception:  # unreadable: generate it again (its name is replaced atomically)
        return False


@contextlib.contextmanager
def _single_threaded_children():
    """Spawned processes inherit the environment: one thread per worker for the numeric
    libraries, unless the caller set them."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    old = {k: os.environ.get(k) for k in keys}
    for k in keys:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)


_QUEUE = None  # a worker's progress queue, set by _init_worker


def _init_worker(queue, parent: int) -> None:
    """A pool worker: report progress on ``queue``, and exit as soon as the parent is gone (a
    killed parent must not leave workers writing the shards it had queued)."""
    import threading

    global _QUEUE
    _QUEUE = queue

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _worker(args):
    spec, cfg, out = args
    return run_shard_reporting(spec, cfg, out, _QUEUE)


def run_shard_reporting(spec: ShardSpec, cfg: SimConfig, out: Path, queue) -> dict:
    """``run_shard`` in a worker process (a pool's or a Ray task's)."""
    try:
        return run_shard(spec, cfg, out, queue)
    except Exception as e:  # libsumo's exceptions do not pickle: send the parent their text
        raise RuntimeError(f"shard {spec.run} ({spec.scenario}): {type(e).__name__}: {e}") \
            from None


def generate(cfg: SimConfig, out: str | Path, workers: int = 1, only: set[int] | None = None,
             progress: bool = True, executor: str = "local") -> dict:
    """Generate (or resume) the dataset ``cfg`` under ``out``; ``only`` restricts the work to some
    shard indices (one cluster job each). Writes the manifests once every shard exists.
    ``executor`` "ray": one Ray task per shard, on the Ray that ``coid.data.executor.use``
    connected (``workers`` is then the cluster's business)."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    body = cfg.to_json()
    if cfg_path.exists():
        try:
            old = json.loads(cfg_path.read_text())
        except ValueError as e:
            raise DataError(f"{cfg_path}: not a simulation config ({e})") from None
        if old != body:
            differ = sorted(k for k in set(old) | set(body) if old.get(k) != body.get(k)) \
                if isinstance(old, dict) else ["all"]
            raise DataError(f"{out} holds data of other settings ({', '.join(differ)} differ, "
                            f"see {cfg_path}); use another --out, or the same settings to "
                            "resume")
    else:
        tmp = cfg_path.with_name(f"config.json.{os.getpid()}.partial")  # jobs may race here
        tmp.write_text(json.dumps(body, indent=1))
        tmp.replace(cfg_path)
    shards = plan(cfg)
    todo = [s for s in shards if (only is None or s.index in only) and not _done(out, s)]
    for s in todo:  # leftovers of a killed run, for the shards this call will write itself
        for p in (out / s.split).glob(f"{s.run}.npz.partial"):
            p.unlink()
    stats = []
    t0 = time.perf_counter()
    total = sum(s.n_pairs for s in todo)
    with tqdm(total=total, desc="simulate", unit="pair", disable=not progress or disabled_by_env(),
              dynamic_ncols=True) as bar:
        if executor == "ray":
            from coid.sim.cluster import run_shards

            stats.extend(run_shards(todo, cfg, out, bar if progress else None))
        elif workers <= 1:
            for s in todo:
                stats.append(run_shard(s, cfg, out, None if not progress else _BarQueue(bar)))
        else:
            # libsumo holds one simulation per process: each worker runs its shards one after
            # another (Traffic closes the last one first), and pays the imports (Open3D, SUMO,
            # ~2.5 s) once, not once a shard; one BLAS/OpenMP thread each, as W workers use W cores
            ctx = mp.get_context("spawn")
            with _single_threaded_children():
                q = ctx.Queue()  # inherited through the initializer: no manager process
                with ctx.Pool(workers, _init_worker, (q, os.getpid())) as pool:
                    res = pool.imap_unordered(_worker, [(s, cfg, out) for s in todo])
                    pending = len(todo)
                    while pending:
                        try:
                            stats.append(res.next(timeout=0.2))
                            pending -= 1
                        except mp.TimeoutError:
                            pass
                        while not q.empty():
                            q.get()
                            bar.update(1)
    wall = time.perf_counter() - t0
    complete = all(_done(out, s) or (s in todo and any(st["run"] == s.run for st in stats))
                   for s in shards)
    if complete:
        write_manifests(out, shards, cfg)
    n = sum(st["pairs"] for st in stats)
    per = (lambda key: sum(st[key] for st in stats) / n) if n else (lambda key: 0.0)
    # cpu_s_per_pair: the process CPU time per pair, all included (imports, SUMO, street):
    # on W free cores, W / cpu_s_per_pair is the rate; wall figures depend on the machine's load
    splits = {sp: sum(s.n_pairs for s in shards if s.split == sp) for sp in SPLITS}
    empty = [sp for sp in SPLITS if not splits[sp]]
    if empty:
        log.warning("warning: %d run%s of %d pairs: %s written, no %s (each split holds whole "
                    "runs; a run is --pairs-per-run pairs, and val/test need at least 3 runs)",
                    len(shards), "s" if len(shards) > 1 else "", cfg.pairs_per_run,
                    ", ".join(f"{sp}/ {k} pairs" for sp, k in splits.items() if k),
                    " or ".join(f"{sp}/" for sp in empty))
    extra = {}
    if cfg.agents > 2:  # a scene of more agents passes the keep rule less often
        extra = {"agents": cfg.agents, "scenes_written": n, "pairs_written": n * cfg.agents
                 * (cfg.agents - 1) // 2, "rejected_frames_per_kept_scene":
                 sum(st["rejected_frames"] for st in stats) / n if n else 0.0}
    return {"shards_written": len(stats), "pairs_written": n, **extra, "splits": splits,
            "wall_s": wall,
            "pairs_per_s": n / wall if wall > 0 and n else 0.0, "complete": complete,
            "cpu_s_per_pair": per("cpu_s"), "render_wall_s_per_pair": per("render_s"),
            "rays_per_pair": per("rays"), "shards": stats}


class _BarQueue:
    def __init__(self, bar):
        self.bar = bar

    def put(self, k):
        self.bar.update(k)


def write_manifests(out: Path, shards: list[ShardSpec], cfg: SimConfig):
    runs = {s.run: {"scenario": s.scenario, "split": s.split} for s in shards}
    for split in SPLITS:
        mine = [s for s in shards if s.split == split]
        if mine:
            npz.write_manifest(out / split, [f"{s.run}.npz" for s in mine],
                               {"runs": {s.run: runs[s.run] for s in mine}})
    npz.write_manifest(out, [s.relpath for s in shards], {"runs": runs, "seed": cfg.seed})
