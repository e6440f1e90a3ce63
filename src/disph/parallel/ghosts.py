"""Ghost (halo) particles: copies of other ranks' particles within reach of a rank's own.

A rank asks with *request boxes*: the bounding boxes of the leaves of a tree over its
own particles that hold flagged (e.g. active) particles, each with a reach (the largest
flagged support in it, times a margin).  Every rank then sends each other rank its
particles j with distance(x_j, box) <= max(reach_box, reach_j) for one of that rank's
boxes (nearest periodic image; ``reach_j`` = H_j when pairs r < max(H_i, H_j) count, as
in the force pass).  The received rows keep the sender's positions: the receiving
tree, periodic like the sender's, takes the nearest image itself.

The exchange remembers which particles went where (by ID), so later calls refresh
fields of the same ghosts (:meth:`GhostExchange.refresh`) or return per-ghost values to
their owners (:meth:`GhostExchange.return_to_owners`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..particles import ParticleSet
from ..tree import box_distance2, build_octree, leaf_hmax, leaves_with, update_node_hmax
from .comm import SerialCommunicator
from .rows import pack_rows, unpack_rows


@nb.njit(cache=True)
def _near_boxes(dim, periodic, box_size, x, reach_own, order, node_start, node_count, first_child, num_children,
                bbox_min, bbox_max, node_reach, box_min, box_max, box_reach, flag):
    """Set ``flag[j]`` for particles within max(box_reach[b], reach_own[j]) of some box b."""
    stack = np.empty(4096, dtype=np.int64)
    for b in range(box_min.shape[0]):
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            node = stack[top]
            reach = max(box_reach[b], node_reach[node])
            d2 = box_distance2(dim, periodic, box_size, box_min[b], box_max[b], bbox_min[node], bbox_max[node])
            if d2 > reach * reach:
                continue
            if first_child[node] >= 0:
                for c in range(first_child[node], first_child[node] + num_children[node]):
                    stack[top] = c
                    top += 1
                continue
            for k in range(node_start[node], node_start[node] + node_count[node]):
                j = order[k]
                if flag[j]:
                    continue
                reach_j = max(box_reach[b], reach_own[j])
                if box_distance2(dim, periodic, box_size, box_min[b], box_max[b], x[j], x[j]) <= reach_j * reach_j:
                    flag[j] = True


def positions_of(all_ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Index in ``all_ids`` of each of ``wanted`` (every one must be present)."""
    sorter = np.argsort(all_ids, kind="stable")
    found = np.searchsorted(all_ids[sorter], wanted)
    found = np.minimum(found, max(len(all_ids) - 1, 0))
    index = sorter[found] if len(all_ids) else found
    if len(wanted) and (len(all_ids) == 0 or not np.array_equal(all_ids[index], wanted)):
        missing = wanted[all_ids[index] != wanted] if len(all_ids) else wanted
        raise RuntimeError(f"particle id {int(missing[0])} is no longer on the rank that sent it as a ghost")
    return index


class GhostExchange:
    """One exchange of ghosts (see the module docstring); ``leaf_size`` sets the request boxes."""

    def __init__(self, comm: SerialCommunicator, dim: int, periodic: bool, box_size, leaf_size: int = 64):
        self.comm = comm
        self.dim = dim
        self.periodic = bool(periodic)
        self.box = np.zeros(3)
        self.box[:dim] = np.asarray(box_size, dtype=np.float64)[:dim]
        self.leaf_size = int(leaf_size)
        self.sent_ids = np.zeros(0, dtype=np.int64)  # grouped by destination rank
        self.send_counts = np.zeros(comm.size, dtype=np.int64)
        self.received_ids = np.zeros(0, dtype=np.int64)  # grouped by source rank
        self.receive_counts = np.zeros(comm.size, dtype=np.int64)

    def _request_boxes(self, tree, flag, reach):
        """(n_boxes, 7): bbox min (3), bbox max (3), reach of the leaves holding flagged particles."""
        if tree is None:
            return np.zeros((0, 7))
        mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, flag)
        leaves = tree.leaves[mask]
        reach_of_leaf = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count,
                                  np.where(flag, reach, 0.0))[mask]
        return np.hstack([tree.node_bbox_min[leaves], tree.node_bbox_max[leaves], reach_of_leaf[:, None]])

    def gather(self, local: ParticleSet, flag: np.ndarray, reach: np.ndarray, reach_own: np.ndarray | None,
               fields=None, around: np.ndarray | None = None, exclude: GhostExchange | None = None
               ) -> dict[str, np.ndarray]:
        """Exchange ghosts (collective).  ``flag``/``reach``: the points to serve and the distance
        to cover around each: this rank's particles, or the positions ``around`` (e.g. ghosts of
        an earlier exchange); ``reach_own``: per particle of this rank, how far it reaches on its
        own (None: 0, gather only); ``exclude``: an earlier exchange whose ghosts are not sent
        again.  Returns the received ghosts' fields (``fields``, default all; others zero),
        grouped by source rank."""
        comm = self.comm
        n = len(local)
        x = np.ascontiguousarray(local.positions)
        tree = build_octree(x, self.dim, self.periodic, self.box[: self.dim], self.leaf_size) if n else None
        request_tree = tree
        if around is not None:
            around = np.ascontiguousarray(around, dtype=np.float64)
            request_tree = build_octree(around, self.dim, self.periodic, self.box[: self.dim], self.leaf_size) \
                if len(around) else None
        boxes = self._request_boxes(request_tree, np.ascontiguousarray(flag, dtype=np.bool_),
                                    np.ascontiguousarray(reach, dtype=np.float64))
        all_boxes, box_counts = comm.allgatherv(boxes)
        box_offsets = np.concatenate([[0], np.cumsum(box_counts)])
        own = np.zeros(n) if reach_own is None else np.ascontiguousarray(reach_own, dtype=np.float64)
        if tree is not None:
            update_node_hmax(tree, own)
        send = []
        for r in range(comm.size):
            chosen = np.zeros(n, dtype=np.bool_)
            rank_boxes = all_boxes[box_offsets[r]: box_offsets[r + 1]]
            if r != comm.rank and tree is not None and len(rank_boxes):
                _near_boxes(self.dim, self.periodic, self.box, x, own, tree.order, tree.node_start, tree.node_count,
                            tree.node_first_child, tree.node_num_children, tree.node_bbox_min, tree.node_bbox_max,
                            tree.node_hmax, np.ascontiguousarray(rank_boxes[:, 0:3]),
                            np.ascontiguousarray(rank_boxes[:, 3:6]), np.ascontiguousarray(rank_boxes[:, 6]), chosen)
            if exclude is not None and chosen.any():
                sent_before = exclude.sent_ids[exclude.offsets()[r]: exclude.offsets()[r + 1]]
                chosen &= ~np.isin(local.ids, sent_before)
            send.append(np.flatnonzero(chosen))
        index = np.concatenate(send).astype(np.int64)
        self.send_counts = np.array([len(s) for s in send], dtype=np.int64)
        self.sent_ids = local.ids[index].copy()
        rows = comm.alltoallv(pack_rows(local, index, fields), self.send_counts)
        self.receive_counts = comm.alltoall(self.send_counts)
        arrays = unpack_rows(local.schema, rows, fields)
        for name, (shape, dtype) in local.schema.items():
            if name not in arrays:
                arrays[name] = np.zeros((len(rows), *shape), dtype=dtype)
        self.received_ids = arrays["ids"].copy()
        return arrays

    def offsets(self) -> np.ndarray:
        """Where each destination's IDs start in ``sent_ids``."""
        return np.concatenate([[0], np.cumsum(self.send_counts)])

    def refresh(self, local_ids: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The current ``values`` (one row per particle of this rank, ordered like ``local_ids``)
        of the ghosts sent in the last :meth:`gather`, as received: grouped by source (collective)."""
        index = positions_of(local_ids, self.sent_ids)
        return self.comm.alltoallv(np.ascontiguousarray(values[index]), self.send_counts)

    def return_to_owners(self, ghost_values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Send one row per received ghost back to its owner (collective).  Returns (ids, rows)
        of this rank's particles that were ghosts elsewhere, one entry per receiving rank."""
        rows = self.comm.alltoallv(np.ascontiguousarray(ghost_values), self.receive_counts)
        return self.sent_ids, rows
