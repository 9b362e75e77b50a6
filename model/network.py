"""The 27-vessel proximal network: vessel table -> compiled topology arrays.

The tables live in ``assets/networks/{paper,reference}.csv`` (read by :mod:`model.io`).
Topology is compiled once into index arrays that the numba kernels use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import Settings

#: Vessel roles at their x = 0 end.
ROLE_INFLOW, ROLE_LA, ROLE_DAUGHTER = 1, 2, 0


@dataclass(frozen=True, slots=True)
class Network:
    """Vessel geometry and connectivity (frozen).

    Attributes
    ----------
    names : tuple of str
        Vessel names, index order.
    is_vein : ndarray of bool, (V,)
    length : ndarray, (V,)
        Tabulated vessel length. [cm]
    radius : ndarray, (V,)
        Reference (unstressed) radius, untapered. [cm]
    parent : ndarray of int, (V,)
        Index of the parent vessel, -1 for the MPA and the four large veins.
    daughters : ndarray of int, (V, 2)
        The two daughters joined at x = L, -1 where there are none.
    paired_vein : ndarray of int, (V,)
        For terminal arteries, the vein joined through the structured tree; -1 otherwise.
    source : str
        Name of the table.
    """

    names: tuple[str, ...]
    is_vein: np.ndarray
    length: np.ndarray
    radius: np.ndarray
    parent: np.ndarray
    daughters: np.ndarray
    paired_vein: np.ndarray
    source: str

    @property
    def n_vessels(self) -> int:
        return len(self.names)

    @property
    def inflow(self) -> int:
        """Index of the vessel fed by the MPA inflow."""
        return int(np.flatnonzero((self.parent < 0) & ~self.is_vein)[0])

    @property
    def la_outlets(self) -> np.ndarray:
        """Indices of the veins whose x = 0 end sits at the left atrium."""
        return np.flatnonzero((self.parent < 0) & self.is_vein)

    @property
    def junction_parents(self) -> np.ndarray:
        """Indices of the vessels with two daughters at x = L (index order)."""
        return np.flatnonzero(self.daughters[:, 0] >= 0)

    @property
    def terminal_arteries(self) -> np.ndarray:
        """Indices of the arteries joined to a vein through a structured tree."""
        return np.flatnonzero(self.paired_vein >= 0)

    def end_nodes(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Graph nodes of the vessels' ends: (start (V,), end (V,), node count).

        Vessel v's x = L end is node v; its x = 0 end is its parent's x = L node (a junction
        is one node), or a node of its own (numbered from V) for the MPA and the large veins.
        """
        V = self.n_vessels
        end = np.arange(V, dtype=np.int64)
        start = np.empty(V, dtype=np.int64)
        nid = V
        for v in range(V):
            if self.parent[v] >= 0:
                start[v] = self.parent[v]
            else:
                start[v] = nid
                nid += 1
        return start, end, nid

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"unknown vessel {name!r}; vessels: {', '.join(self.names)}") from None

    def grid_points(self, settings: Settings) -> tuple[np.ndarray, np.ndarray]:
        """Intervals N per vessel and grid spacing h per vessel (numerics §2.1, Q4).

        Returns
        -------
        N : ndarray of int, (V,)
            Number of grid intervals (nodes 0..N).
        h : ndarray, (V,)
            Grid spacing. [cm]
        """
        h0 = 1.0 / settings.points_per_cm
        if settings.grid == "floor":
            # The reference truncates the double product pts*L to an int.
            N = np.array([int(math.floor(settings.points_per_cm * L)) for L in self.length])
            h = np.full(self.n_vessels, h0)
        else:
            # floor keeps h >= h0, so the CFL margin is never below the reference grid's
            N = np.array([max(2, int(math.floor(L / h0 + 1e-9))) for L in self.length])
            h = self.length / N
        return N, h

    def min_tree_root_radius(self) -> float:
        """Smallest root radius of the structured trees (terminal artery radius). [cm]"""
        return float(self.radius[self.terminal_arteries].min())


def from_table(rows: list[dict[str, str]], source: str) -> Network:
    """Compile rows of a vessel table (``index,name,kind,length_cm,radius_cm,parent,
    paired_vein``) into a Network. Raises ValueError on an inconsistent table."""
    rows = sorted(rows, key=lambda r: int(r["index"]))
    names = tuple(r["name"] for r in rows)
    if len(set(names)) != len(names):
        raise ValueError(f"network {source}: duplicate vessel names")
    idx = {n: i for i, n in enumerate(names)}

    def ref(name: str, field: str) -> int:
        if not name:
            return -1
        if name not in idx:
            raise ValueError(f"network {source}: {field} {name!r} is not a vessel")
        return idx[name]

    is_vein = np.array([r["kind"] == "vein" for r in rows])
    length = np.array([float(r["length_cm"]) for r in rows])
    radius = np.array([float(r["radius_cm"]) for r in rows])
    parent = np.array([ref(r["parent"], "parent") for r in rows], dtype=np.int64)
    paired = np.array([ref(r["paired_vein"], "paired_vein") for r in rows], dtype=np.int64)
    daughters = -np.ones((len(rows), 2), dtype=np.int64)
    for i, p in enumerate(parent):
        if p < 0:
            continue
        slot = 0 if daughters[p, 0] < 0 else 1
        if daughters[p, slot] >= 0:
            raise ValueError(f"network {source}: {names[p]} has more than two daughters")
        daughters[p, slot] = i
    for i in range(len(rows)):
        if (daughters[i, 0] >= 0) != (daughters[i, 1] >= 0):
            raise ValueError(f"network {source}: {names[i]} has exactly one daughter")
        if daughters[i, 0] < 0 and paired[i] < 0 and parent[i] >= 0 and not is_vein[i]:
            raise ValueError(f"network {source}: artery {names[i]} has no outlet")
    if np.any(length <= 0) or np.any(radius <= 0):
        raise ValueError(f"network {source}: lengths and radii must be positive")
    return Network(names, is_vein, length, radius, parent, daughters, paired, source)
