"""Synthetic CoID pairs: two connected vehicles at a street intersection, numpy only.

The project's embedded default data, for the demo and the tests. It is meant to resemble the CAD
benchmark (see the data README) statistically, not to replace it:

- scene: two crossing roads (``lanes_per_direction`` lanes each way, right-hand traffic) with
  sidewalks; cars (most of the traffic), trucks, buses and motorcycles drive the lanes with a
  simple car-following rule and traffic lights; pedestrians walk the sidewalks;
- a run (episode) is a sequence of frames ``frame_dt`` apart; two connected vehicles (the egos)
  approach the intersection from different arms, wait in the queue before their stop lines and
  cross near the end of the run, so frames of one run are strongly correlated, as in CAD;
- each ego has a front camera (120 deg FOV, 1920x1080, up to 70 m); an object is observed when in
  view, not hidden behind nearer objects' footprints (angular occlusion) and not randomly missed;
- positions: the visible centre in the camera frame with depth noise along the ray, its pixel
  (pinhole), its world position through the clean pose and through a noisy GNSS pose whose error
  per vehicle is a slowly varying part plus per-frame jitter (rigid within a pair: one error per
  vehicle and frame);
- appearance: 900-d HOG-like rows from a small palette of looks per class plus view-dependent
  perturbation, so appearance helps but aliases.

Frames are kept only when both views and the pair fall in CAD's ranges (5-18 objects per view,
3-12 covisible), as the CAD authors' processing did.

    pairs = generate_pairs(300, seed=0)
    write_dataset("synthetic.npz", 1000, seed=0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coid.data.types import FEATURE_DIM, Observation, Pair

PERSON, CAR, MOTORCYCLE, BUS, TRUCK = 0, 2, 3, 5, 7
# footprint length, width, height (m): mean, then spread (a normal per object, at least 0.3 m)
SIZES = {CAR: ((4.5, 1.85, 1.5), (0.4, 0.1, 0.1)),
         TRUCK: ((8.0, 2.5, 3.3), (1.5, 0.1, 0.3)),
         BUS: ((12.0, 2.55, 3.2), (0.5, 0.05, 0.1)),
         MOTORCYCLE: ((2.1, 0.8, 1.5), (0.15, 0.05, 0.05)),
         PERSON: ((0.6, 0.6, 1.75), (0.1, 0.1, 0.1))}
# lane directions: northbound, southbound, eastbound, westbound (world x east, y north, z up)
DIRECTIONS = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
N_BLOCKS, BLOCK = 25, 36  # HOG layout: 25 blocks of 2x2 cells x 9 orientations
assert N_BLOCKS * BLOCK == FEATURE_DIM


@dataclass
class SyntheticConfig:
    """The generator's defaults; ``generate_pairs(**config)`` overrides any field."""

    # road layout
    lanes_per_direction: int = 2
    lane_width: float = 3.5
    sidewalk_width: float = 3.0
    arm_length: float = 90.0  # each lane is a loop of 2 * arm_length: leavers re-enter far away
    # traffic (per run, drawn uniformly from the ranges)
    vehicles_per_lane: tuple[int, int] = (2, 5)
    pedestrians: tuple[int, int] = (0, 6)  # on the 8 sidewalks together
    vehicle_classes: tuple[tuple[int, float], ...] = ((CAR, 0.93), (TRUCK, 0.03), (BUS, 0.02),
                                                      (MOTORCYCLE, 0.02))
    speed: tuple[float, float] = (6.0, 12.0)  # desired speed of road vehicles, m/s
    standstill_gap: tuple[float, float] = (1.5, 5.0)  # metres to the car ahead in a queue
    lane_jitter: float = 0.4  # metres off the lane centre, either side
    walk_speed: tuple[float, float] = (0.8, 1.6)
    standing_fraction: float = 0.5  # pedestrians waiting at a corner
    light_cycle_s: float = 40.0
    frame_dt: float = 0.5  # seconds between frames of a run
    # egos
    ego_start: tuple[float, float] = (-70.0, -30.0)  # along the approach, 0 = intersection centre
    ego_hold: tuple[float, float] = (0.0, 20.0)  # where an ego waits: this far before the line
    ego_exit: float = 45.0  # an ego that has crossed stops here (it never leaves the scene)
    cross_frames: tuple[int, int] = (0, 6)  # an ego crosses when this few pairs remain to its run
    # camera and detector
    image_size: tuple[int, int] = (1920, 1080)
    fov_deg: float = 120.0
    camera_height: tuple[float, float] = (1.5, 2.0)
    max_range: float = 70.0
    min_visible: float = 0.3  # least unoccluded fraction of the footprint's angular extent
    occluder_height: float = 0.9  # an occluder must be this tall relative to what it hides
    miss_rate: float = 0.03
    far_miss: float = 0.12  # extra miss probability at max_range (quadratic in range)
    surface_fraction: float = 0.25  # visible centre: this far from the centre toward the surface
    depth_noise: tuple[float, float] = (0.02, 0.1)  # sigma = a * range + b, metres, along the ray
    pixel_noise: float = 2.0
    # GNSS error per vehicle: a slowly varying part (stationary Gauss-Markov, time constant
    # gnss_tau_s) holding gnss_slow_share of the variance, plus per-frame jitter; 0.35 gives
    # consecutive frames CAD's correlation of the pair offset (about 0.35)
    gnss_sigma_xy: float = 1.2
    gnss_sigma_yaw_deg: float = 0.2
    gnss_tau_s: float = 30.0
    gnss_slow_share: float = 0.35
    # frames kept (CAD's ranges)
    objects_per_view: tuple[int, int] = (5, 18)
    covisible_per_pair: tuple[int, int] = (3, 12)
    # runs
    pairs_per_run: float = 40.0  # mean, used when n_runs is not given
    run_size_spread: float = 1.0  # lognormal sigma of run sizes: CAD's runs differ greatly
    # a run ends early, passing the rest of its share on, after this many frames in a row kept
    # none: once an ego has crossed (the views part), or at any time (a scene too sparse)
    patience_crossed: int = 12
    patience: int = 200
    # appearance: see Looks
    palette: tuple[tuple[int, int], ...] = ((CAR, 8), (PERSON, 5), (TRUCK, 3), (BUS, 2),
                                            (MOTORCYCLE, 3))
    look_generic: float = 0.7  # standard deviations of the parts (see Looks)
    look_class: float = 0.2
    look_palette: float = 0.3
    look_side: float = 0.4
    look_object: float = 0.3
    look_noise: float = 0.35
    look_noise_range: float = 40.0  # the noise doubles at this range
    look_quality_spread: float = 0.7
    look_power: tuple[float, float] = (1.0, 2.0)
    first_pair_id: int = 0


def hog_normalise(raw: np.ndarray) -> np.ndarray:
    """scikit-image's L2-Hys per block: L2-normalise, clip at 0.2, renormalise; rows get norm 5."""
    b = np.abs(raw).reshape(len(raw), N_BLOCKS, BLOCK)
    b = b / np.maximum(np.linalg.norm(b, axis=2, keepdims=True), 1e-12)
    b = np.minimum(b, 0.2)
    b = b / np.maximum(np.linalg.norm(b, axis=2, keepdims=True), 1e-12)
    return b.reshape(len(raw), FEATURE_DIM)


class Looks:
    """The appearance model: a raw row is a power of the absolute value of a sum of Gaussian parts.

    Parts: generic (shared by all: common gradient statistics), class, palette entry (objects of
    one entry look alike: perceptual aliasing), side of the entry seen (front, left, back, right,
    blended by the viewing bearing), individual, and per-observation noise growing with range
    (smaller crops). The parts' weights set how alike two rows are. Palette entries are numbered
    over all classes; an object draws one entry of its class.
    """

    def __init__(self, cfg: SyntheticConfig, rng: np.random.Generator):
        self.cfg = cfg
        generic = cfg.look_generic * rng.normal(size=FEATURE_DIM)
        cls = {c: cfg.look_class * rng.normal(size=FEATURE_DIM) for c in SIZES}
        self.entries = {}  # class -> its global entry numbers
        base = []
        for c, k in cfg.palette:
            self.entries[c] = np.arange(len(base), len(base) + k)
            base += [generic + cls[c] + cfg.look_palette * rng.normal(size=FEATURE_DIM)
                     for _ in range(k)]
        self.base = np.array(base)
        self.side = cfg.look_side * rng.normal(size=(len(base), 4, FEATURE_DIM))

    def draw(self, label: int, rng: np.random.Generator) -> int:
        return int(rng.choice(self.entries[label]))

    def raw(self, entry: np.ndarray, individual: np.ndarray, view: np.ndarray, dist: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        """[n, 900] raw rows; ``view``: the camera's bearing in each object's own frame."""
        c = self.cfg
        w = np.maximum(np.cos(view[:, None] - np.arange(4) * np.pi / 2), 0.0)  # F, L, B, R
        w /= np.linalg.norm(w, axis=1, keepdims=True)  # L2: a blend as varied as one side
        side = (w[:, None, :] @ self.side[entry])[:, 0]
        n = len(entry)
        # crops differ in quality (blur, truncation, light) beyond range: a lognormal factor
        quality = np.exp(c.look_quality_spread * rng.normal(size=n))
        noise = (c.look_noise * (1.0 + dist / c.look_noise_range) * quality)[:, None] * \
            rng.normal(size=individual.shape)
        # a power above 1 makes blocks peakier, as real HOG blocks are (CAD's row statistics);
        # it varies per crop (textured or plain)
        power = rng.uniform(*c.look_power, n)[:, None]
        return np.abs(self.base[entry] + side + c.look_object * individual + noise) ** power


class Scene:
    """One run's intersection: road vehicles (egos included) in lane loops, and pedestrians.

    Every object lives in a fixed slot; a vehicle leaving a lane loop is a new actor (new id,
    class, size and look) re-entering at the far end.
    """

    def __init__(self, cfg: SyntheticConfig, looks: Looks, rng: np.random.Generator):
        self.cfg, self.looks, self.rng = cfg, looks, rng
        self.next_id = 0
        self.t = 0.0
        self.light_offset = rng.uniform(0, cfg.light_cycle_s)
        k = cfg.lanes_per_direction
        self.road_half = k * cfg.lane_width
        self.stop_line = -(self.road_half + 2.0)
        # lane l: direction l // k, lane l % k from the road centre outward (right-hand traffic)
        self.lane_dir = np.repeat(DIRECTIONS, k, axis=0)
        right = np.stack([self.lane_dir[:, 1], -self.lane_dir[:, 0]], 1)
        self.lane_off = right * ((np.arange(4 * k) % k + 0.5) * cfg.lane_width)[:, None]

        # the egos: two different approach arms, any lane of each
        arms = rng.choice(4, 2, replace=False)
        ego_lanes = arms * k + rng.integers(0, k, 2)
        ego_s = rng.uniform(*cfg.ego_start, 2)
        self.cols: dict[str, list] = {n: [] for n in (
            "lane", "s", "v", "v_des", "label", "size", "oid", "entry", "individual",
            "walk_arm", "walk_side", "heading", "gap", "lateral")}
        self.ego = []
        for lane, s in zip(ego_lanes, ego_s, strict=True):
            self.ego.append(self._add_vehicle(int(lane), float(s), label=CAR))
        for lane in range(4 * k):
            for _ in range(rng.integers(cfg.vehicles_per_lane[0], cfg.vehicles_per_lane[1] + 1)):
                self._try_place(lane)
        for _ in range(rng.integers(cfg.pedestrians[0], cfg.pedestrians[1] + 1)):
            self._add_pedestrian(int(rng.integers(4)), float(rng.choice([-1.0, 1.0])))
        self.a = {n: np.array(v) for n, v in self.cols.items()}
        self.ego = np.array(self.ego)
        self.holding = np.ones(2, bool)  # egos wait in the queue before the line until released
        self.hold = self.stop_line - rng.uniform(*cfg.ego_hold, 2)
        self.cross_frames = rng.integers(cfg.cross_frames[0], cfg.cross_frames[1] + 1, 2)
        self.cam_h = rng.uniform(*cfg.camera_height, 2)
        # GNSS error per ego: dx, dy (m), dyaw (rad); the slow part from its stationary law
        sigma = np.array([cfg.gnss_sigma_xy, cfg.gnss_sigma_xy, np.radians(cfg.gnss_sigma_yaw_deg)])
        self.slow_sigma = sigma * np.sqrt(cfg.gnss_slow_share)
        self.jitter_sigma = sigma * np.sqrt(1.0 - cfg.gnss_slow_share)
        self.gnss_slow = rng.normal(size=(2, 3)) * self.slow_sigma
        self.gnss = self.gnss_slow + rng.normal(size=(2, 3)) * self.jitter_sigma

    # -- population ---------------------------------------------------------------------------
    def _identity(self, label: int):
        mean, spread = SIZES[label]
        size = np.maximum(np.array(mean) + self.rng.normal(size=3) * spread, 0.3)
        entry = self.looks.draw(label, self.rng)
        self.next_id += 1
        return size, entry, self.rng.normal(size=FEATURE_DIM), self.next_id - 1

    def _vehicle_class(self) -> int:
        labels, p = zip(*self.cfg.vehicle_classes, strict=True)
        return int(self.rng.choice(labels, p=np.array(p) / sum(p)))

    def _add(self, **values):
        for name, col in self.cols.items():
            col.append(values.get(name, 0))
        return len(self.cols["s"]) - 1

    def _add_vehicle(self, lane: int, s: float, label: int | None = None) -> int:
        label = self._vehicle_class() if label is None else label
        size, entry, individual, oid = self._identity(label)
        v_des = self.rng.uniform(*self.cfg.speed)
        return self._add(lane=lane, s=s, v=v_des, v_des=v_des, label=label, size=size, oid=oid,
                         entry=entry, individual=individual, walk_arm=-1, walk_side=0.0,
                         heading=0.0, **self._driver())

    def _driver(self) -> dict:
        """How a driver queues and keeps to the lane: irregular, so queues are no lattice."""
        c = self.cfg
        return {"gap": self.rng.uniform(*c.standstill_gap),
                "lateral": self.rng.uniform(-c.lane_jitter, c.lane_jitter)}

    def _try_place(self, lane: int, tries: int = 30):
        """A vehicle at a random free place of the lane loop (none if the lane is full)."""
        loop = 2 * self.cfg.arm_length
        c = self.cols
        taken = [(s, sz[0]) for ln, s, sz in zip(c["lane"], c["s"], c["size"], strict=True)
                 if ln == lane]
        for _ in range(tries):
            s = self.rng.uniform(-self.cfg.arm_length, self.cfg.arm_length)
            # clear of every vehicle already there, whatever this one's class turns out to be
            if all(abs((s - s2 + loop / 2) % loop - loop / 2) > (l2 + 12.0) / 2 + 2.0
                   for s2, l2 in taken):
                self._add_vehicle(lane, s)
                return

    def _add_pedestrian(self, arm: int, side: float):
        c = self.cfg
        size, entry, individual, oid = self._identity(PERSON)
        standing = self.rng.random() < c.standing_fraction
        s = self.road_half + (self.rng.uniform(0.5, 3.0) if standing
                              else self.rng.uniform(3.0, c.arm_length))
        v = 0.0 if standing else self.rng.uniform(*c.walk_speed) * self.rng.choice([-1, 1])
        self._add(lane=-1, s=s, v=v, v_des=abs(v), label=PERSON, size=size, oid=oid, entry=entry,
                  individual=individual, walk_arm=arm, walk_side=side,
                  heading=self.rng.uniform(-np.pi, np.pi))

    # -- motion -------------------------------------------------------------------------------
    def green(self, lane: np.ndarray) -> np.ndarray:
        """Lights: north-south lanes, then east-west ones, each green for a half cycle less 2 s."""
        c = self.cfg.light_cycle_s
        phase = (self.t + self.light_offset) % c
        ns = self.lane_dir[lane, 0] == 0.0
        ns_green = phase < c / 2 - 2.0
        ew_green = c / 2 <= phase < c - 2.0
        return np.where(ns, ns_green, ew_green)

    def step(self):
        """Advance ``frame_dt``: car following with lights, pedestrians walking, GNSS drift."""
        cfg, a, dt = self.cfg, self.a, self.cfg.frame_dt
        loop, headway, accel = 2 * cfg.arm_length, 1.0, 2.5
        # road vehicles sorted by lane, then along it; each follows the next one of its lane,
        # the front one follows the rear one round the loop
        veh = np.nonzero(a["lane"] >= 0)[0]
        order = veh[np.lexsort((a["s"][veh], a["lane"][veh]))]
        lane, s, half = a["lane"][order], a["s"][order], a["size"][order, 0] / 2
        min_gap = a["gap"][order]
        i = np.arange(len(order))
        last = np.append(lane[1:] != lane[:-1], True)
        leader = np.where(last, np.searchsorted(lane, lane, "left"), i + 1)
        gap = s[leader] - half[leader] + np.where(last, loop, 0.0) - (s + half)
        # a red stop line stops those before it; an ego waits at its hold point until released,
        # then crosses whatever the light and stops at the exit
        before = s + half <= self.stop_line + 0.1
        line = np.where(before & ~self.green(lane), self.stop_line, np.inf)
        for e, slot in enumerate(self.ego):
            j = int(np.nonzero(order == slot)[0][0])
            line[j] = self.hold[e] if self.holding[e] and before[j] else cfg.ego_exit
        gap = np.minimum(gap, line + min_gap - (s + half))
        v_safe = np.maximum(0.0, (gap - min_gap) / headway)
        v = np.minimum.reduce([a["v_des"][order], a["v"][order] + accel * dt, v_safe])
        a["v"][order] = v
        a["s"][order] = s + v * dt
        for slot in np.nonzero((a["lane"] >= 0) & (a["s"] > cfg.arm_length))[0]:
            self._respawn(slot)
        walk = a["lane"] < 0
        a["s"][walk] += a["v"][walk] * dt
        lo, hi = self.road_half + 0.5, cfg.arm_length
        out = walk & ((a["s"] < lo) | (a["s"] > hi))
        a["v"][out] *= -1.0  # turn back at the ends of the sidewalk
        a["s"][walk] = np.clip(a["s"][walk], lo, hi)
        rho = np.exp(-dt / cfg.gnss_tau_s)
        self.gnss_slow = rho * self.gnss_slow + np.sqrt(1 - rho ** 2) * self.slow_sigma * \
            self.rng.normal(size=(2, 3))
        self.gnss = self.gnss_slow + self.rng.normal(size=(2, 3)) * self.jitter_sigma
        self.t += dt

    def _respawn(self, slot: int):
        a = self.a
        label = self._vehicle_class()
        size, entry, individual, oid = self._identity(label)
        a["s"][slot] -= 2 * self.cfg.arm_length
        a["label"][slot], a["size"][slot], a["entry"][slot] = label, size, entry
        a["individual"][slot], a["oid"][slot] = individual, oid
        a["v_des"][slot] = self.rng.uniform(*self.cfg.speed)
        for name, value in self._driver().items():
            a[name][slot] = value

    # -- geometry -----------------------------------------------------------------------------
    def layout(self) -> tuple[np.ndarray, np.ndarray]:
        """[n, 2] world footprint centres and [n] headings (rad) of every object."""
        a = self.a
        n = len(a["s"])
        xy, heading = np.zeros((n, 2)), a["heading"].astype(float).copy()
        veh = a["lane"] >= 0
        ln = a["lane"][veh]
        d = self.lane_dir[ln]
        right = np.stack([d[:, 1], -d[:, 0]], 1)
        xy[veh] = a["s"][veh, None] * d + self.lane_off[ln] + a["lateral"][veh, None] * right
        heading[veh] = np.arctan2(self.lane_dir[ln, 1], self.lane_dir[ln, 0])
        walk = ~veh
        arm_dir = DIRECTIONS[a["walk_arm"][walk]]  # outward along the arm
        perp = np.stack([-arm_dir[:, 1], arm_dir[:, 0]], 1)
        off = self.road_half + self.cfg.sidewalk_width / 2
        xy[walk] = a["s"][walk, None] * arm_dir + (a["walk_side"][walk] * off)[:, None] * perp
        moving = walk & (a["v"] != 0)
        heading[moving] = np.arctan2(*(DIRECTIONS[a["walk_arm"][moving]]
                                       * np.sign(a["v"][moving])[:, None]).T[::-1])
        return xy, heading

    def clean_pose(self, e: int, xy: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """[4, 4] camera-to-world of ego ``e``: camera x right, y down, z forward (det +1)."""
        slot = self.ego[e]
        c, s = np.cos(heading[slot]), np.sin(heading[slot])
        pose = np.eye(4)
        pose[:3, :3] = np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])
        pose[:3, 3] = [xy[slot, 0], xy[slot, 1], self.cam_h[e]]
        return pose

    def gnss_pose(self, e: int, clean: np.ndarray) -> np.ndarray:
        dx, dy, dyaw = self.gnss[e]
        c, s = np.cos(dyaw), np.sin(dyaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pose = clean.copy()
        pose[:3, :3] = rz @ clean[:3, :3]
        pose[:3, 3] += [dx, dy, 0.0]
        return pose

    def observe(self, e: int, xy: np.ndarray, heading: np.ndarray) -> Observation:
        """What ego ``e``'s camera and detector report now."""
        cfg, a, rng = self.cfg, self.a, self.rng
        clean = self.clean_pose(e, xy, heading)
        cam = clean[:2, 3]
        fwd, right = clean[:2, 2], clean[:2, 0]
        size = a["size"]
        others = np.arange(len(xy)) != self.ego[e]

        # footprint corners -> angular extent in the camera's bird's-eye plane
        u = np.stack([np.cos(heading), np.sin(heading)], 1)
        v = np.stack([-u[:, 1], u[:, 0]], 1)
        corners = (xy[:, None] + np.array([1, 1, -1, -1])[None, :, None] * (size[:, None, :1] / 2)
                   * u[:, None] + np.array([1, -1, 1, -1])[None, :, None]
                   * (size[:, None, 1:2] / 2) * v[:, None])
        rel = corners - cam
        az = np.arctan2(rel @ right, rel @ fwd)  # [n, 4]
        lo, hi = az.min(1), az.max(1)

        # visible centre: from the footprint centre toward the camera, a fraction of the way to
        # where the camera ray enters the footprint (depth hits the near surface, the detector
        # box centres on the object)
        ray_l = np.stack([((cam - xy) * u).sum(1), ((cam - xy) * v).sum(1)], 1)  # cam, local
        dist_c = np.maximum(np.linalg.norm(ray_l, axis=1), 1e-6)
        d_l = -ray_l / dist_c[:, None]  # unit direction camera -> centre, local frame
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-size[:, :2] / 2 - ray_l) / d_l
            t2 = (size[:, :2] / 2 - ray_l) / d_l
        t_enter = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf).max(1)
        to_surface = np.clip(dist_c - t_enter, 0.0, dist_c)  # centre to surface along the ray
        p_xy = xy + (cam - xy) / dist_c[:, None] * (cfg.surface_fraction * to_surface)[:, None]
        q = p_xy - cam
        x_c, z_c = q @ right, q @ fwd
        y_c = self.cam_h[e] - size[:, 2] / 2
        pts = np.stack([x_c, y_c, z_c], 1)
        rng3 = np.linalg.norm(pts, axis=1)

        half_fov = np.radians(cfg.fov_deg) / 2
        in_view = others & (z_c > 0.5) & (np.abs(np.arctan2(x_c, z_c)) < half_fov) & \
            (rng3 <= cfg.max_range)
        # angular occlusion: sample each footprint's extent, a sample is hidden when a nearer,
        # tall enough object's extent covers it
        k = np.linspace(0.05, 0.95, 9)
        samples = lo[:, None] + (hi - lo)[:, None] * k  # [n, 9]
        occluder = others & (z_c > 0) & (np.abs(lo) < np.pi / 2)
        nearer = (rng3[None, :] < rng3[:, None]) & occluder[None, :] & \
            (size[None, :, 2] >= cfg.occluder_height * size[:, None, 2])  # [target, occluder]
        np.fill_diagonal(nearer, False)
        covered = ((samples[:, :, None] >= lo[None, None, :])
                   & (samples[:, :, None] <= hi[None, None, :]) & nearer[:, None, :]).any(2)
        visible = 1.0 - covered.mean(1)
        p_miss = cfg.miss_rate + cfg.far_miss * (rng3 / cfg.max_range) ** 2
        seen = in_view & (visible >= cfg.min_visible) & (rng.random(len(xy)) >= p_miss)
        idx = np.nonzero(seen)[0]

        # measurements
        p = pts[idx]
        r = rng3[idx]
        sigma = cfg.depth_noise[0] * r + cfg.depth_noise[1]
        pos = p * ((r + sigma * rng.normal(size=len(idx))) / r)[:, None]
        w, h = cfg.image_size
        f = (w / 2) / np.tan(half_fov)
        pix = np.stack([w / 2 + f * p[:, 0] / p[:, 2], h / 2 + f * p[:, 1] / p[:, 2]], 1)
        pix = np.clip(pix + cfg.pixel_noise * rng.normal(size=pix.shape), 0, [w - 1, h - 1])
        gnss = self.gnss_pose(e, clean)
        view = np.arctan2(ray_l[idx, 1], ray_l[idx, 0])  # camera bearing in the object's frame
        raw = self.looks.raw(a["entry"][idx], a["individual"][idx], view, r, rng)
        return Observation(
            features=hog_normalise(raw).astype(np.float16),
            pos=pos.astype(np.float32),
            pos_world=(pos @ gnss[:3, :3].T + gnss[:3, 3]).astype(np.float32),
            pix=pix.astype(np.float32),
            label=a["label"][idx].astype(np.int16),
            object_id=a["oid"][idx].astype(np.int64),
            gnss_pose=gnss, clean_pose=clean,
            pos_world_clean=(pos @ clean[:3, :3].T + clean[:3, 3]).astype(np.float32),
            meta={"source": "synthetic", "vehicle": "ab"[e]})


def _run_sizes(n_pairs: int, n_runs: int, cfg: SyntheticConfig,
               rng: np.random.Generator) -> list[int]:
    """Pairs per run: at least one each, the rest spread with lognormal weights."""
    w = rng.lognormal(0.0, cfg.run_size_spread, n_runs)
    return (1 + rng.multinomial(n_pairs - n_runs, w / w.sum())).tolist()


def generate_pairs(n_pairs: int, seed: int = 0, n_runs: int | None = None,
                   **config) -> list[Pair]:
    """``n_pairs`` synthetic pairs over ``n_runs`` runs (default: about one per
    ``pairs_per_run`` pairs), deterministic given ``seed``; ``config`` overrides
    ``SyntheticConfig`` fields.

    A run that stops yielding pairs (see ``patience``) passes the rest of its share to the next
    one (after the last, a further run is added), so n_runs is a target, rarely exceeded.
    """
    cfg = SyntheticConfig(**config)
    if n_pairs < 0:
        raise ValueError(f"n_pairs must be >= 0, got {n_pairs}")
    if n_pairs == 0:
        return []
    n_runs = max(1, round(n_pairs / cfg.pairs_per_run)) if n_runs is None else int(n_runs)
    if not 1 <= n_runs <= n_pairs:
        raise ValueError(f"n_runs must be between 1 and n_pairs ({n_pairs}), got {n_runs}")
    looks = Looks(cfg, np.random.default_rng([seed, 0]))
    sizes = _run_sizes(n_pairs, n_runs, cfg, np.random.default_rng([seed, 1]))
    pairs: list[Pair] = []
    r = 0
    while r < len(sizes):
        made = _run(cfg, looks, np.random.default_rng([seed, 2, r]), sizes[r], f"{r:03d}",
                    cfg.first_pair_id + len(pairs))
        pairs.extend(made)
        short = sizes[r] - len(made)
        if short:
            if r + 1 == len(sizes):
                sizes.append(0)
            sizes[r + 1] += short
        r += 1
    return pairs


def _run(cfg: SyntheticConfig, looks: Looks, rng: np.random.Generator, quota: int, run: str,
         first_id: int) -> list[Pair]:
    """Up to ``quota`` pairs of one run: step the scene, keep the frames in CAD's ranges."""
    scene = Scene(cfg, looks, rng)
    pairs: list[Pair] = []
    (n_lo, n_hi), (k_lo, k_hi) = cfg.objects_per_view, cfg.covisible_per_pair
    idle, step = 0, 0
    while len(pairs) < quota and idle <= (cfg.patience if scene.holding.all()
                                          else cfg.patience_crossed):
        xy, heading = scene.layout()
        obs_a, obs_b = scene.observe(0, xy, heading), scene.observe(1, xy, heading)
        k = len(np.intersect1d(obs_a.object_id, obs_b.object_id))
        if n_lo <= len(obs_a) <= n_hi and n_lo <= len(obs_b) <= n_hi and k_lo <= k <= k_hi:
            frame = f"{step:04d}"
            for o in (obs_a, obs_b):
                o.meta.update(run=run, frame=frame)
            pairs.append(Pair(obs_a, obs_b, first_id + len(pairs), run, frame))
            idle = 0
        else:
            idle += 1
        # an ego crosses once its run needs only its last few pairs
        holding = scene.holding & ((quota - len(pairs)) > scene.cross_frames)
        if (holding != scene.holding).any():
            idle = 0  # the patience after crossing counts from the release
        scene.holding = holding
        scene.step()
        step += 1
    return pairs


def write_dataset(path, n_pairs: int, seed: int = 0, **kwargs) -> None:
    """Generate ``n_pairs`` pairs and write them as one .npz pair file (CAD's layout)."""
    from coid.data import npz

    arrays = npz.from_pairs(generate_pairs(n_pairs, seed, **kwargs))
    arrays["source"] = np.array(f"coid.sim.synthetic seed={seed}")
    npz.save(path, arrays)
