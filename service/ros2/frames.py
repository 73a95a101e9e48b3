"""Planar frames: rigid transforms ``(x, y, yaw)`` and a tf2-like tree of them.

A transform ``T_a_b`` (frame ``b`` in frame ``a``) maps coordinates in ``b`` to coordinates in
``a``; :func:`compose` ``(T_a_b, T_b_c) -> T_a_c``. The tree holds, per child frame, its parent
and the transform (tf2's rule: one parent per frame, the latest transform wins) and refuses a
transform that would close a loop, so every lookup walks a finite chain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.ros2 import Pose2

IDENTITY = Pose2(0.0, 0.0, 0.0)
MAX_DEPTH = 64
"""Longest parent chain a lookup walks (tf trees of real robots are a few frames deep)."""


def compose(a: Pose2, b: Pose2) -> Pose2:
    """``T_x_a * T_a_b``: ``b`` given in ``a``, ``a`` in ``x`` -> ``b`` in ``x``."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y,
                 math.remainder(a.yaw + b.yaw, math.tau))


def inverse(a: Pose2) -> Pose2:
    """``T_b_a`` of ``T_a_b``."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2(-c * a.x - s * a.y, s * a.x - c * a.y, -a.yaw)


class TfLoop(ValueError):
    """A transform that would make a frame its own ancestor."""


class NoPath(LookupError):
    """Two frames not connected in the tree."""


@dataclass(frozen=True, slots=True)
class Edge:
    parent: str
    transform: Pose2  # the child in the parent


class FrameTree:
    """Transforms between frames, child -> (parent, transform). Not thread-safe: one robot's
    tree is changed and read under that robot's lock."""

    def __init__(self) -> None:
        self._edges: dict[str, Edge] = {}

    def __len__(self) -> int:
        return len(self._edges)

    def set(self, parent: str, child: str, transform: Pose2) -> None:
        """Store ``child`` in ``parent``; raises :class:`TfLoop` (storing nothing) when
        ``child`` is ``parent`` or one of its ancestors."""
        frame: str | None = parent
        for _ in range(MAX_DEPTH + 1):
            if frame == child:
                raise TfLoop(f"the transform {parent} -> {child} closes a loop: {child} is "
                             f"already an ancestor of {parent}")
            edge = self._edges.get(frame) if frame is not None else None
            if edge is None:
                break
            frame = edge.parent
        else:
            raise TfLoop(f"the transform {parent} -> {child} makes a chain over {MAX_DEPTH} "
                         "frames deep")
        self._edges[child] = Edge(parent, transform)

    def _to_root(self, frame: str) -> tuple[str, Pose2]:
        """``frame``'s root and ``T_root_frame``."""
        acc = IDENTITY
        for _ in range(MAX_DEPTH):
            edge = self._edges.get(frame)
            if edge is None:
                return frame, acc
            acc = compose(edge.transform, acc)
            frame = edge.parent
        raise NoPath(f"frame chain over {MAX_DEPTH} deep")  # unreachable: set() refuses it

    def lookup(self, target: str, source: str) -> Pose2:
        """``T_target_source``: coordinates in ``source`` -> ``target``; raises
        :class:`NoPath` when the two frames have no common root."""
        if target == source:
            return IDENTITY
        root_t, t = self._to_root(target)
        root_s, s = self._to_root(source)
        if root_t != root_s:
            raise NoPath(f"no transform from {source!r} to {target!r} (their roots are "
                         f"{root_s!r} and {root_t!r})")
        return compose(inverse(t), s)
