"""Graphs over an observation's objects."""

from coid.graph.delaunay import (
    EDGE_ATTRS,
    PLANES,
    build_graph,
    cartesian_pseudo,
    delaunay_edges,
    edge_attributes,
)

__all__ = ["EDGE_ATTRS", "PLANES", "build_graph", "cartesian_pseudo", "delaunay_edges",
           "edge_attributes"]
