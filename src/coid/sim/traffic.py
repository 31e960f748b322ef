"""SUMO traffic through libsumo: random demand per episode, pedestrians, and the two connected
vehicles (CAVs) that approach the junction: from crossing arms, from opposite arms, or one beside
or behind the other on the same arm, in CAD's proportions.

SUMO drives everything by its own rules (traffic lights, right of way, car following, yielding
to pedestrians at crossings). libsumo runs one simulation per process, so each worker process
runs its episodes one after another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coid.sim.meshes import KINDS
from coid.sim.scenes import Layout

STEP = 0.1  # s: 10 FPS, the CAD camera rate

VCLASS = {"car": "passenger", "van": "delivery", "truck": "truck", "bus": "bus",
          "motorcycle": "motorcycle"}
# demand mix: mostly cars, as in CAD (88 % of its detections are cars, 11 % people)
# (trucks and buses are big, so they are seen far more often than they are driven: keep them rare)
VEHICLE_MIX = {"car": 0.93, "van": 0.058, "truck": 0.003, "bus": 0.005, "motorcycle": 0.004}


CAPACITY = {"roundabout": 0.55, "tee": 0.8}


@dataclass
class Actor:
    sumo_id: str
    kind: str
    x: float  # footprint centre, world frame
    y: float
    yaw: float  # radians, counter-clockwise from +x


@dataclass
class Demand:
    """Per-episode demand, drawn at random from these ranges."""

    # with the parked cars, these give CAD's objects per view (median 9, 90th percentile 13-14)
    vehicles_per_hour: tuple[float, float] = (250.0, 600.0)  # per approach
    pedestrians: tuple[int, int] = (6, 16)  # on the sidewalks at any time
    # Encounters: how the two CAVs meet sets what appearance can do (HOG matches what both
    # cameras see from one side). The shares are round numbers between CAD's run mix and its pair
    # mix, since each CAD run is one encounter; the counts are in docs/sim.md.
    same_share: float = 0.3  # the two CAVs on one arm: side by side on two lanes, else in a file
    opposite_share: float = 0.2  # from opposite arms; the rest from crossing arms
    pedestrian_radius: float = 35.0  # m along their edge from the junction, where they appear


class Traffic:
    """One SUMO episode on ``layout``; ``step()`` advances 0.1 s."""

    def __init__(self, layout: Layout, seed: int, rng: np.random.Generator,
                 demand: Demand | None = None):
        import libsumo
        import sumolib

        self.t = libsumo
        self.layout = layout
        self.rng = rng
        d = demand or Demand()
        # a one-lane ring or stem takes less traffic than two lanes with lights
        self.rate = rng.uniform(*d.vehicles_per_hour) / 3600.0 * CAPACITY.get(layout.name, 1.0)
        self.n_ped = int(rng.integers(d.pedestrians[0], d.pedestrians[1] + 1))
        self.ped_radius = d.pedestrian_radius
        self.same_share, self.opposite_share = d.same_share, d.opposite_share
        if self.t.isLoaded():
            self.t.close()
        self.t.start([sumolib.checkBinary("sumo"), "-n", str(layout.net_file), "--step-length",
                      str(STEP), "--seed", str(seed % 2**31), "--no-step-log", "true",
                      "--no-warnings", "true", "--time-to-teleport", "60",
                      "--pedestrian.model", "striping", "--collision.action", "none"])
        for kind, (_, length, width) in KINDS.items():
            if kind == "person":
                continue
            self.t.vehicletype.copy("DEFAULT_VEHTYPE", kind)
            self.t.vehicletype.setVehicleClass(kind, VCLASS[kind])
            self.t.vehicletype.setLength(kind, length)
            self.t.vehicletype.setWidth(kind, width)
            self.t.vehicletype.setSpeedFactor(kind, float(rng.uniform(0.8, 1.1)))
        self.routes: dict[str, list[str]] = {}
        for a in layout.fringe_in:
            for b in layout.fringe_out:
                r = self.t.simulation.findRoute(a, b)
                if r.edges and len(r.edges) > 1 and b != _reverse(a):
                    rid = f"r{len(self.routes)}"
                    self.t.route.add(rid, list(r.edges))
                    self.routes[rid] = list(r.edges)
        self.edges = [e[0] for e in _plain_edges(layout)]
        self.n = 0
        self.kinds: dict[str, str] = {}
        self._depart: dict[str, str] = {}

    def close(self):
        if self.t.isLoaded():
            self.t.close()

    # -- demand ---------------------------------------------------------------------------------
    def _add_vehicle(self, route: str, kind: str, vid: str | None = None,
                     lane: str = "random") -> str:
        vid = vid or f"v{self.n}"
        self.n += 1
        self.t.vehicle.add(vid, route, typeID=kind, departLane=lane, departSpeed="max")
        self._depart[vid] = self.routes[route][0]
        self.kinds[vid] = kind
        return vid

    def _add_person(self, on_edge_pos: bool = True):
        pid = f"p{self.n}"
        self.n += 1
        e1, e2 = self.rng.choice(self.edges, 2, replace=False)
        length = self.t.lane.getLength(f"{e1}_0")
        # people gather near the junction (corners, crossings), where both CAVs can see them
        near = min(length, self.ped_radius)
        pos = length - self.rng.uniform(0, near) if e1 in self.layout.fringe_in else \
            self.rng.uniform(0, near)
        try:
            stages = self.t.simulation.findIntermodalRoute(e1, e2, modes="")
            if not stages:
                return
            self.t.person.add(pid, e1, float(pos))
            self.t.person.setSpeed(pid, float(self.rng.uniform(0.8, 1.5)))
            for s in stages:
                self.t.person.appendStage(pid, s)
        except self.t.TraCIException:  # an unreachable pair: skip it
            return
        self.kinds[pid] = "person"

    def step(self):
        kinds = list(VEHICLE_MIX)
        p = np.array(list(VEHICLE_MIX.values()))
        # an approach whose last vehicle still waits to get in takes no more: a backlog would
        # grow without end in a jam, and the CAVs would wait behind it
        pending = {self._depart.get(v)
                   for v in self.t.simulation.getPendingVehicles()}
        for a in self.layout.fringe_in:
            draw = self.rng.random()
            if a in pending:
                continue
            if draw < self.rate * STEP:
                routes = [r for r, e in self.routes.items() if e[0] == a]
                if routes:
                    self._add_vehicle(str(self.rng.choice(routes)),
                                      str(self.rng.choice(kinds, p=p / p.sum())))
        deficit = self.n_ped - self.t.person.getIDCount()
        for _ in range(min(max(deficit, 0), 3)):
            self._add_person()
        self.t.simulationStep()

    def warm_up(self, seconds: float):
        for _ in range(int(seconds / STEP)):
            self.step()

    def add_cavs(self, n: int = 2) -> tuple[str, ...]:
        """``n`` connected cars entering the map towards the junction; two as ``_add_two``, more
        from the arms in a random order, one per arm, then a second lane (or a file) of each."""
        if n == 2:
            return self._add_two()
        arms = [str(e) for e in self.rng.permutation(self.layout.fringe_in)]
        cavs = []
        for k in range(n):
            edge = arms[k % len(arms)]
            lanes = self._driving_lanes(edge)
            lane = lanes[(k // len(arms)) % len(lanes)]
            cavs.append(self._add_vehicle(self._route_from(edge), "car", f"cav{self.n}",
                                          lane=str(int(lane))))
        return tuple(cavs)

    def _add_two(self) -> tuple[str, str]:
        """Two connected cars entering the map towards the junction: on the same arm (side by
        side on an arm of two lanes or more where the layout has one, else one behind the other),
        from opposite arms or from crossing arms, drawn with the demand's shares."""
        arms = self.layout.fringe_in
        draw = self.rng.random()
        if draw < self.same_share:
            lanes = {e: self._driving_lanes(e) for e in arms}
            # CAD's same-arm pairs are a median 4 m apart: abreast, rarely in a file
            wide = [e for e in arms if len(lanes[e]) >= 2]
            a = str(self.rng.choice(wide or arms))
            pick = self.rng.permutation(lanes[a])[:2] if a in wide else [lanes[a][0]] * 2
            # one lane: SUMO inserts the second once the first has left it room
            return tuple(self._add_vehicle(self._route_from(a), "car", f"cav{self.n}",
                                           lane=str(int(k))) for k in pick)
        a = str(self.rng.choice(arms))
        others = [e for e in arms if e != a]
        facing = [e for e in others if float(self._heading(e) @ self._heading(a)) < -0.7]
        crossing = [e for e in others if e not in facing]
        # an arm with no opposite (a T-junction's stem) meets a crossing one instead, and one
        # with no crossing arm an opposite one
        if draw < self.same_share + self.opposite_share:
            b = str(self.rng.choice(facing or crossing))
        else:
            b = str(self.rng.choice(crossing or facing))
        return tuple(self._add_vehicle(self._route_from(e), "car", f"cav{self.n}")
                     for e in (a, b))

    def _driving_lanes(self, edge: str) -> list[int]:
        return [k for k in range(self.t.edge.getLaneNumber(edge))  # lane 0 is the sidewalk
                if "passenger" in self.t.lane.getAllowed(f"{edge}_{k}")]

    def _route_from(self, edge: str) -> str:
        return str(self.rng.choice([r for r, edges in self.routes.items() if edges[0] == edge]))

    # -- state ----------------------------------------------------------------------------------
    def _heading(self, edge: str) -> np.ndarray:
        shape = np.array(self.t.lane.getShape(f"{edge}_0"))
        d = shape[-1] - shape[0]
        return d / np.linalg.norm(d)

    def alive(self, vid: str) -> bool:
        return vid in self.t.vehicle.getIDList()

    def actors(self) -> list[Actor]:
        out = []
        for vid in self.t.vehicle.getIDList():
            x, y = self.t.vehicle.getPosition(vid)  # the front bumper's centre
            yaw = math.radians(90.0 - self.t.vehicle.getAngle(vid))
            half = KINDS[self.kinds.get(vid, "car")][1] / 2
            out.append(Actor(vid, self.kinds.get(vid, "car"), x - half * math.cos(yaw),
                             y - half * math.sin(yaw), yaw))
        for pid in self.t.person.getIDList():
            x, y = self.t.person.getPosition(pid)
            yaw = math.radians(90.0 - self.t.person.getAngle(pid))
            out.append(Actor(pid, "person", x, y, yaw))
        return out

    def front(self, vid: str) -> tuple[float, float, float]:
        """(x, y, yaw) of a vehicle's front bumper."""
        x, y = self.t.vehicle.getPosition(vid)
        return x, y, math.radians(90.0 - self.t.vehicle.getAngle(vid))


def _reverse(edge: str) -> str:
    a, _, b = edge.partition("_")
    return f"{b}_{a}"


def _plain_edges(layout: Layout):
    from coid.sim.scenes import net_spec

    return net_spec(layout.name).edges
