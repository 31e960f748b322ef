"""Five street intersections: each a SUMO network (plain XML through netconvert) and its 3D layout.

World frame: SUMO's map frame, x east, y north, z up, metres, right-handed; the junction (or the
roundabout's centre) lies near the origin. The 3D layout (roads, kerbs, crossings, buildings, trees,
poles, parked cars) is derived from the built network, so roads in 3D are where SUMO drives.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCENARIOS = ("cross", "tee", "offset", "avenue", "roundabout")
ARM = 160.0  # length of each approach, m: long enough to see 70 m ahead before the junction


@dataclass
class NetSpec:
    """A network in SUMO's plain format: nodes (id, x, y, type) and edges (id, from, to, lanes,
    speed m/s, shape or None)."""

    nodes: list[tuple]
    edges: list[tuple]
    centre: tuple[float, float] = (0.0, 0.0)


def _two_way(a, b, lanes=1, speed=13.9, shape=None):
    rev = None if shape is None else shape[::-1]
    return [(f"{a}_{b}", a, b, lanes, speed, shape), (f"{b}_{a}", b, a, lanes, speed, rev)]


def net_spec(name: str) -> NetSpec:
    """The plain-XML description of scenario ``name``."""
    tl, pr = "traffic_light", "priority"
    if name == "cross":  # four-way crossing, two lanes each way, traffic lights
        nodes = [("C", 0, 0, tl), ("N", 0, ARM, pr), ("S", 0, -ARM, pr), ("E", ARM, 0, pr),
                 ("W", -ARM, 0, pr)]
        edges = [e for o in "NSEW" for e in _two_way("C", o, 2)]
        return NetSpec(nodes, edges)
    if name == "tee":  # T-junction, the stem yields to the through road
        nodes = [("C", 0, 0, pr), ("E", ARM, 0, pr), ("W", -ARM, 0, pr), ("S", 0, -ARM, pr)]
        edges = _two_way("C", "E", 2) + _two_way("C", "W", 2) + _two_way("C", "S", 1, 11.1)
        return NetSpec(nodes, edges)
    if name == "offset":  # two T-junctions 30 m apart on a through road (a staggered crossing)
        nodes = [("C1", -15, 0, tl), ("C2", 15, 0, tl), ("W", -ARM, 0, pr), ("E", ARM, 0, pr),
                 ("N", -15, ARM, pr), ("S", 15, -ARM, pr)]
        edges = (_two_way("C1", "W", 2) + _two_way("C1", "C2", 2) + _two_way("C2", "E", 2)
                 + _two_way("C1", "N", 1, 11.1) + _two_way("C2", "S", 1, 11.1))
        return NetSpec(nodes, edges)
    if name == "avenue":  # a three-lane avenue crossing a one-lane street, traffic lights
        nodes = [("C", 0, 0, tl), ("N", 0, ARM, pr), ("S", 0, -ARM, pr), ("E", ARM, 0, pr),
                 ("W", -ARM, 0, pr)]
        edges = (_two_way("C", "E", 3, 16.7) + _two_way("C", "W", 3, 16.7)
                 + _two_way("C", "N", 1, 11.1) + _two_way("C", "S", 1, 11.1))
        return NetSpec(nodes, edges)
    if name == "roundabout":  # four arms on a one-lane ring of radius 22 m, counter-clockwise
        r, nodes, edges = 22.0, [], []
        ring = ["RE", "RN", "RW", "RS"]
        outer = {"RE": ("E", ARM, 0), "RN": ("N", 0, ARM), "RW": ("W", -ARM, 0),
                 "RS": ("S", 0, -ARM)}
        for i, rid in enumerate(ring):
            a = i * math.pi / 2
            nodes.append((rid, r * math.cos(a), r * math.sin(a), pr))
            o, x, y = outer[rid]
            nodes.append((o, x, y, pr))
            edges += _two_way(rid, o, 1)
        for i, rid in enumerate(ring):
            a0, nxt = i * math.pi / 2, ring[(i + 1) % 4]
            arc = [(r * math.cos(a0 + t), r * math.sin(a0 + t))
                   for t in np.linspace(0, math.pi / 2, 9)]
            edges.append((f"{rid}_{nxt}", rid, nxt, 1, 8.3, arc))
        return NetSpec(nodes, edges)
    raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")


def _plain_xml(spec: NetSpec, directory: Path) -> tuple[Path, Path]:
    nod = ET.Element("nodes")
    for nid, x, y, typ in spec.nodes:
        ET.SubElement(nod, "node", id=nid, x=f"{x:.3f}", y=f"{y:.3f}", type=typ)
    edg = ET.Element("edges")
    for eid, a, b, lanes, speed, shape in spec.edges:
        attrs = dict(id=eid, to=b, numLanes=str(lanes), speed=f"{speed:.2f}", sidewalkWidth="3.0",
                     width="3.3")
        attrs["from"] = a
        if shape is not None:
            attrs["shape"] = " ".join(f"{x:.3f},{y:.3f}" for x, y in shape)
        ET.SubElement(edg, "edge", **attrs)
    paths = directory / "plain.nod.xml", directory / "plain.edg.xml"
    ET.ElementTree(nod).write(paths[0])
    ET.ElementTree(edg).write(paths[1])
    return paths


def cache_dir() -> Path:
    return Path(os.environ.get("COID_SIM_CACHE", Path.home() / ".cache" / "coid" / "sim"))


def build_net(name: str, directory: Path | None = None) -> Path:
    """Build (once, cached by content) the SUMO network of scenario ``name``; returns its path."""
    import sumolib

    spec = net_spec(name)
    key = hashlib.sha1(repr((spec.nodes, spec.edges, NET_OPTIONS)).encode()).hexdigest()[:10]
    directory = Path(directory or cache_dir())
    directory.mkdir(parents=True, exist_ok=True)
    out = directory / f"{name}-{key}.net.xml"
    if out.exists():
        return out
    with tempfile.TemporaryDirectory() as tmp:
        nod, edg = _plain_xml(spec, Path(tmp))
        partial = Path(tmp) / "net.xml"
        cmd = [sumolib.checkBinary("netconvert"), "-n", str(nod), "-e", str(edg), "-o",
               str(partial), *NET_OPTIONS]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"netconvert failed for {name}: {res.stderr[-2000:]}")
        os.replace(partial, out)  # atomic: parallel workers may build the same net
    return out


# sidewalks come from the edges' sidewalkWidth; crossings and walking areas let people cross
NET_OPTIONS = ("--crossings.guess", "true", "--walkingareas", "true", "--no-turnarounds", "true",
               "--roundabouts.guess", "true", "--junctions.corner-detail", "6",
               "--default.junctions.radius", "8", "--tls.default-type", "static",
               "--no-warnings", "true", "--offset.disable-normalization", "true")


# ----------------------------------------------------------------------------------------------
@dataclass
class Lane:
    shape: np.ndarray  # [k, 2]
    width: float
    kind: str  # "road", "sidewalk", "crossing", "walkingarea"
    edge: str


@dataclass
class Layout:
    """What the renderer and the traffic need of one scenario's built network."""

    name: str
    net_file: Path
    centre: np.ndarray
    lanes: list[Lane]
    junctions: list[np.ndarray]  # junction outline polygons [k, 2]
    fringe_in: list[str] = field(default_factory=list)  # edges entering from the map's edge
    fringe_out: list[str] = field(default_factory=list)


def load_layout(name: str, net_file: Path) -> Layout:
    root = ET.parse(net_file).getroot()
    lanes, junctions = [], []
    for e in root.iter("edge"):
        fn = e.get("function", "")
        for ln in e.iter("lane"):
            shape = np.array([[float(v) for v in p.split(",")[:2]]
                              for p in ln.get("shape").split()])
            allow = ln.get("allow", "")
            if fn == "crossing":
                kind = "crossing"
            elif fn == "walkingarea":
                kind = "walkingarea"
            elif allow == "pedestrian":
                kind = "sidewalk"
            elif fn == "internal":
                continue  # inside junction outlines, drawn as the junction surface
            else:
                kind = "road"
            lanes.append(Lane(shape, float(ln.get("width", 3.2)), kind, e.get("id")))
    for j in root.iter("junction"):
        if j.get("type") == "internal" or not j.get("shape"):
            continue
        junctions.append(np.array([[float(v) for v in p.split(",")[:2]]
                                   for p in j.get("shape").split()]))
    spec = net_spec(name)
    outer = {n[0] for n in spec.nodes if math.hypot(n[1], n[2]) > ARM - 1 or abs(n[1]) > ARM - 1
             or abs(n[2]) > ARM - 1}
    fin = [e[0] for e in spec.edges if e[1] in outer]
    fout = [e[0] for e in spec.edges if e[2] in outer]
    centre = np.mean([[n[1], n[2]] for n in spec.nodes if n[0] not in outer], axis=0)
    return Layout(name, net_file, centre, lanes, junctions, fin, fout)


def layout(name: str, directory: Path | None = None) -> Layout:
    return load_layout(name, build_net(name, directory))
