"""Numba kernels of a bounding-volume hierarchy over cell boxes: which cells' boxes hold a
point, or meet a box, whatever the cells' sizes (grids cluster cells a thousand-fold
toward walls, which a uniform bin grid cannot follow).

The boxes are sorted along a Morton curve of their centres; the tree is implicit and
balanced: node ``t`` covers sorted entries ``lo .. hi - 1``, its children ``2 t + 1``
and ``2 t + 2`` the two halves, and a node of at most LEAF entries is a leaf. Each
node's box bounds its entries' boxes. Queries walk it with a small explicit stack.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline, kernel

LEAF = 4
STACK = 64  # deeper than any tree of 2^60 entries


def n_nodes(m: int) -> int:
    """Size of the implicit tree's node array for ``m`` entries."""
    leaves = 1
    while leaves * LEAF < m:
        leaves *= 2
    return 2 * leaves - 1


@kernel
def build_node_boxes(boxes, node_boxes) -> None:
    """Each node's box (``node_boxes`` (nodes, 6), filled here) over the sorted entry
    boxes ``boxes`` (M, 6), children before parents (a post-order walk)."""
    m = boxes.shape[0]
    node_boxes[:, :3] = np.inf
    node_boxes[:, 3:] = -np.inf
    if m == 0:
        return
    stack_t = np.empty(STACK, dtype=np.int64)
    stack_lo = np.empty(STACK, dtype=np.int64)
    stack_hi = np.empty(STACK, dtype=np.int64)
    done = np.zeros(node_boxes.shape[0], dtype=np.bool_)
    top = 0
    stack_t[0], stack_lo[0], stack_hi[0] = 0, 0, m
    while top >= 0:
        t, lo, hi = stack_t[top], stack_lo[top], stack_hi[top]
        if hi - lo <= LEAF:
            for e in range(lo, hi):
                for a in range(3):
                    node_boxes[t, a] = min(node_boxes[t, a], boxes[e, a])
                    node_boxes[t, 3 + a] = max(node_boxes[t, 3 + a], boxes[e, 3 + a])
            done[t] = True
            top -= 1
            continue
        left, right = 2 * t + 1, 2 * t + 2
        if done[left] and done[right]:
            for a in range(3):
                node_boxes[t, a] = min(node_boxes[left, a], node_boxes[right, a])
                node_boxes[t, 3 + a] = max(node_boxes[left, 3 + a], node_boxes[right, 3 + a])
            done[t] = True
            top -= 1
            continue
        mid = (lo + hi) // 2
        top += 1
        stack_t[top], stack_lo[top], stack_hi[top] = left, lo, mid
        top += 1
        stack_t[top], stack_lo[top], stack_hi[top] = right, mid, hi


@inline
def box_holds(box, p) -> bool:
    return box[0] <= p[0] <= box[3] and box[1] <= p[1] <= box[4] and box[2] <= p[2] <= box[5]


@inline
def boxes_meet(box, lo0, lo1, lo2, hi0, hi1, hi2) -> bool:
    return (
        box[0] <= hi0 and lo0 <= box[3] and box[1] <= hi1 and lo1 <= box[4]
        and box[2] <= hi2 and lo2 <= box[5]
    )  # fmt: skip


@kernel
def entries_meeting(node_boxes, boxes, m, lo0, lo1, lo2, hi0, hi1, hi2, out) -> int:
    """The sorted entries whose boxes meet the box (lo, hi), written to ``out`` (at most
    its size); returns how many there are (more than ``out`` holds when it overflows)."""
    if m == 0:
        return 0
    stack_t = np.empty(STACK, dtype=np.int64)
    stack_lo = np.empty(STACK, dtype=np.int64)
    stack_hi = np.empty(STACK, dtype=np.int64)
    top = 0
    stack_t[0], stack_lo[0], stack_hi[0] = 0, 0, m
    count = 0
    while top >= 0:
        t, lo, hi = stack_t[top], stack_lo[top], stack_hi[top]
        top -= 1
        if not boxes_meet(node_boxes[t], lo0, lo1, lo2, hi0, hi1, hi2):
            continue
        if hi - lo <= LEAF:
            for e in range(lo, hi):
                if boxes_meet(boxes[e], lo0, lo1, lo2, hi0, hi1, hi2):
                    if count < out.size:
                        out[count] = e
                    count += 1
            continue
        mid = (lo + hi) // 2
        top += 1
        stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 1, lo, mid
        top += 1
        stack_t[top], stack_lo[top], stack_hi[top] = 2 * t + 2, mid, hi
    return count
