"""A graph of named frames and the rigid motions between them."""

from __future__ import annotations

import warnings
from collections import deque
from dataclasses import dataclass

import numpy as np

from camgeo import _backend
from camgeo._validation import broadcast_batch, check_at_least
from camgeo.lie.se3 import Pose

__all__ = ["FrameGraph", "FrameLoop", "InconsistentFramesWarning"]

# The default tolerances of check_consistency and of the query warning: far above the
# rounding of a few float64 compositions (1e-15), far below a measured pose's error.
_ROT_ATOL_RAD = 1e-6
_TRANS_ATOL = 1e-6


class InconsistentFramesWarning(UserWarning):
    """A query whose frames are joined by two paths that give different poses."""


@dataclass(frozen=True)
class FrameLoop:
    """A loop of frames whose poses do not compose to the identity.

    Attributes
    ----------
    frames : tuple of str
        The frames around the loop, ``(a, b, ..., z)`` for the loop
        ``a -> b -> ... -> z -> a``.
    rotation_error_rad : float
        The angle between two poses ``z_from_a`` of the loop's last frame from
        its first: the edge between them, and the composition of the edges
        ``a -> b -> ... -> z`` (the largest over a batch).
    translation_error : float
        The distance between their translations, in the graph's length unit.
    """

    frames: tuple[str, ...]
    rotation_error_rad: float
    translation_error: float

    def __repr__(self) -> str:
        loop = " -> ".join((*self.frames, self.frames[0]))
        return (
            f"FrameLoop({loop}: rotation error {self.rotation_error_rad:.3g} rad, "
            f"translation error {self.translation_error:.3g})"
        )


class FrameGraph:
    """Named frames joined by poses; any two connected frames can be related.

    Edges are added as ``graph.add(to, from, to_from_pose)`` and queried as
    ``graph.pose(to, from)`` -> ``to_from_pose``: names always come in the
    order of the pose's name, so that the call reads like the variable it
    fills (``cam_from_tool_tip = graph.pose("cam", "tool_tip")``). A query
    composes the edges along the shortest path (fewest edges), inverting the
    edges it walks backwards.

    Where a loop of edges does not compose to the identity (two measurements
    of one relation that disagree), a query whose path could go either way
    round it warns (:class:`InconsistentFramesWarning`), and
    :meth:`check_consistency` lists every such loop with its rotation and
    translation errors. Edges composed along a path must have batch shapes
    that broadcast; a ValueError names the edges that do not.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> graph = FrameGraph()
    >>> graph.add("world", "robot", Pose(np.eye(3), [1.0, 0.0, 0.0]))
    >>> graph.add("robot", "cam", Pose(np.eye(3), [0.0, 0.0, 0.5]))
    >>> graph.pose("cam", "world").translation
    array([-1. ,  0. , -0.5])
    >>> graph.pose("cam", "world").frames
    ('cam', 'world')
    """

    def __init__(self):
        # _edges[to][from] holds to_from; every edge is stored in both directions.
        self._edges: dict[str, dict[str, Pose]] = {}
        self._loops: tuple[FrameLoop, ...] | None = None  # the inconsistent loops, cached

    @property
    def frames(self) -> tuple[str, ...]:
        """The names of the frames, in the order they were first added."""
        return tuple(self._edges)

    def __contains__(self, frame: str) -> bool:
        return frame in self._edges

    def __repr__(self) -> str:
        edges = sum(len(neighbours) for neighbours in self._edges.values()) // 2
        return f"FrameGraph(frames={list(self._edges)}, edges={edges})"

    def add(self, to_frame: str, from_frame: str, to_from: Pose) -> None:
        """Add (or replace) ``to_from``, mapping ``from_frame`` coordinates to ``to_frame``.

        A pose that carries frame names must carry ``(to_frame, from_frame)``.
        Replacing an edge (a tracked marker moves) keeps the rest of the graph.
        """
        for argument, name in (("to_frame", to_frame), ("from_frame", from_frame)):
            if not isinstance(name, str) or not name:
                raise TypeError(f"{argument} must be a non-empty str; got {name!r}")
        if to_frame == from_frame:
            raise ValueError(f"from_frame must differ from to_frame; got {to_frame!r} twice")
        if not isinstance(to_from, Pose):
            raise TypeError(f"to_from must be a Pose; got {type(to_from).__name__}")
        if to_from.frames is not None and to_from.frames != (to_frame, from_frame):
            raise ValueError(
                f"to_from must be {to_frame}_from_{from_frame}; "
                f"got a pose named {to_from.frames[0]}_from_{to_from.frames[1]}"
            )
        pose = to_from.with_frames((to_frame, from_frame))
        self._edges.setdefault(to_frame, {})[from_frame] = pose
        self._edges.setdefault(from_frame, {})[to_frame] = pose.inverse()
        self._loops = None

    def remove(self, to_frame: str, from_frame: str) -> None:
        """Remove the edge between two frames (frames left without edges are dropped)."""
        self._check_known(to_frame, "to_frame")
        self._check_known(from_frame, "from_frame")
        if from_frame not in self._edges[to_frame]:
            raise ValueError(f"no edge between {to_frame!r} and {from_frame!r}")
        del self._edges[to_frame][from_frame]
        del self._edges[from_frame][to_frame]
        self._loops = None
        for frame in (to_frame, from_frame):
            if not self._edges[frame]:
                del self._edges[frame]

    def path(self, to_frame: str, from_frame: str) -> list[str]:
        """The frames on the shortest path, from ``from_frame`` to ``to_frame`` inclusive."""
        self._check_known(to_frame, "to_frame")
        self._check_known(from_frame, "from_frame")
        previous: dict[str, str | None] = {from_frame: None}
        queue = deque([from_frame])
        while queue:
            frame = queue.popleft()
            if frame == to_frame:
                break
            for neighbour in self._edges[frame]:
                if neighbour not in previous:
                    previous[neighbour] = frame
                    queue.append(neighbour)
        if to_frame not in previous:
            raise ValueError(
                f"frame {to_frame!r} is not connected to frame {from_frame!r} in this graph"
            )
        path = [to_frame]
        while path[-1] != from_frame:
            path.append(previous[path[-1]])
        return path[::-1]

    def pose(self, to_frame: str, from_frame: str) -> Pose:
        """``to_from``: the pose mapping ``from_frame`` coordinates to ``to_frame`` coordinates."""
        path = self.path(to_frame, from_frame)
        if len(path) == 1:
            anchor = next(iter(self._edges[to_frame].values()))
            return Pose.identity(
                anchor.shape, frames=(to_frame, from_frame), like=anchor.translation
            )
        result = self._compose(path)
        self._warn_if_ambiguous(path)
        return result

    def check_consistency(
        self, *, rot_atol_rad: float = _ROT_ATOL_RAD, trans_atol: float = _TRANS_ATOL
    ) -> tuple[FrameLoop, ...]:
        """The loops of the graph whose poses disagree beyond a tolerance (empty: consistent).

        Every loop is checked through a cycle basis: a spanning tree of each
        connected part (shortest paths from its first frame), and for each
        edge off the tree the loop it closes. The loop's error compares the
        edge with the composition of the tree's path between its two frames.
        When all of them agree within the tolerances, every two paths between
        two frames agree (to about the tolerance times the loops they differ by).

        Parameters
        ----------
        rot_atol_rad : float
            The largest rotation error accepted, in radians.
        trans_atol : float
            The largest translation error accepted, in the graph's length unit.

        Returns
        -------
        tuple of FrameLoop
            The loops beyond either tolerance, the largest rotation error first.

        Raises
        ------
        ValueError
            If the edges of a loop have batch shapes that do not broadcast
            (the message names the edges).

        Examples
        --------
        >>> import numpy as np
        >>> from camgeo import Pose
        >>> forward = lambda z: Pose(np.eye(3), [0.0, 0.0, z])
        >>> graph = FrameGraph()
        >>> graph.add("world", "robot", forward(1.0))
        >>> graph.add("robot", "cam", forward(0.5))
        >>> graph.check_consistency()
        ()
        >>> graph.add("world", "cam", forward(1.6))  # 0.1 off
        >>> graph.check_consistency()
        (FrameLoop(cam -> world -> robot -> cam: rotation error 0 rad, translation error 0.1),)
        """
        rot_atol_rad = check_at_least("rot_atol_rad", rot_atol_rad, 0.0)
        trans_atol = check_at_least("trans_atol", trans_atol, 0.0)
        loops = [
            loop
            for loop in self._all_loops(strict=True)
            if loop.rotation_error_rad > rot_atol_rad or loop.translation_error > trans_atol
        ]
        return tuple(sorted(loops, key=lambda loop: -loop.rotation_error_rad))

    # Helpers ------------------------------------------------------------------------

    def _compose(self, path: list[str]) -> Pose:
        """``path[-1]_from_path[0]`` along the path's edges; a ValueError naming mismatched ones."""
        edges = [
            self._edges[frame][previous] for previous, frame in zip(path, path[1:], strict=False)
        ]
        shapes = {pose.shape for pose in edges}
        if len(shapes) > 1:
            broadcast_batch(
                {f"{pose.frames[0]}_from_{pose.frames[1]}": pose.shape for pose in edges}
            )
        result = edges[0]
        for edge in edges[1:]:
            result = edge @ result
        return result

    def _tree(self, root: str) -> dict[str, str | None]:
        """Breadth-first parents from ``root`` over its connected part."""
        parent: dict[str, str | None] = {root: None}
        queue = deque([root])
        while queue:
            frame = queue.popleft()
            for neighbour in self._edges[frame]:
                if neighbour not in parent:
                    parent[neighbour] = frame
                    queue.append(neighbour)
        return parent

    def _all_loops(self, *, strict: bool) -> list[FrameLoop]:
        """One loop per edge off a spanning tree, with its errors (uncached)."""
        loops, seen = [], set()
        for root in self._edges:
            if root in seen:
                continue
            parent = self._tree(root)
            seen.update(parent)
            order = {frame: k for k, frame in enumerate(parent)}
            for u in parent:
                for v in self._edges[u]:
                    if order[v] <= order[u] or parent[v] == u or parent[u] == v:
                        continue  # each edge once, tree edges skipped
                    up_u, up_v = self._up(parent, u), self._up(parent, v)
                    common = next(frame for frame in up_u if frame in set(up_v))
                    arc = up_v[: up_v.index(common)] + up_u[up_u.index(common) :: -1]
                    # arc runs v -> ... -> common -> ... -> u through the tree; the edge closes it.
                    try:
                        through_tree = self._compose(arc)
                    except ValueError:
                        if strict:
                            raise
                        continue
                    edge = self._edges[u][v]
                    rotation = _backend.to_numpy(edge.rotation_angle_to(through_tree))
                    translation = _backend.to_numpy(edge.translation_distance_to(through_tree))
                    loops.append(
                        FrameLoop(
                            tuple(arc),
                            float(np.max(rotation)),
                            float(np.max(translation)),
                        )
                    )
        return loops

    @staticmethod
    def _up(parent: dict[str, str | None], frame: str) -> list[str]:
        chain = [frame]
        while parent[chain[-1]] is not None:
            chain.append(parent[chain[-1]])
        return chain

    def _warn_if_ambiguous(self, path: list[str]) -> None:
        if self._loops is None:
            self._loops = tuple(
                loop
                for loop in self._all_loops(strict=False)
                if loop.rotation_error_rad > _ROT_ATOL_RAD or loop.translation_error > _TRANS_ATOL
            )
        on_path = set(path)
        for loop in self._loops:
            if len(on_path.intersection(loop.frames)) >= 2:
                warnings.warn(
                    f"pose({path[-1]!r}, {path[0]!r}): two paths between these frames disagree, "
                    f"by {loop.rotation_error_rad:.3g} rad and {loop.translation_error:.3g} "
                    f"around the loop {' -> '.join((*loop.frames, loop.frames[0]))}; the "
                    "shortest path is used (see FrameGraph.check_consistency)",
                    InconsistentFramesWarning,
                    stacklevel=3,
                )
                return

    def apply(self, to_frame: str, from_frame: str, points):
        """Map points (..., N, 3) from ``from_frame`` to ``to_frame``."""
        return self.pose(to_frame, from_frame).apply(points)

    def _check_known(self, frame: str, argument: str) -> None:
        if frame not in self._edges:
            known = ", ".join(repr(name) for name in self._edges) or "none"
            raise ValueError(f"{argument} names an unknown frame {frame!r}; known frames: {known}")
