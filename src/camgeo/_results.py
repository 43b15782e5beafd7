"""The base of every ``*Result``: ``success``, ``reason``, truthiness and the repr header.

A result is a frozen dataclass (``repr=False``) deriving from :class:`Result`,
with ``success`` and ``reason`` as fields or properties. Failure is a value
the caller inspects, not an exception (scikit-image's ``FailedEstimation``)::

    result = find_camera_pose(...)
    if not result:  # repr(result) reads "CameraPoseResult(failure: <reason>, ...)"
        print(result.reason)
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["InlierCount", "Result"]


class Result:
    """Mixin of the result dataclasses: ``bool(result)`` is ``result.success``.

    Subclasses provide ``success`` (bool) and ``reason`` (str: why
    ``success`` is False, "" or a note on success) and may override
    :meth:`_repr_fields`. The repr opens with ``Name(success`` or
    ``Name(failure: <reason>`` (``: <reason>`` after ``success`` too when
    the reason is not empty), then the fields.
    """

    __slots__ = ()

    success: bool
    reason: str

    def __bool__(self) -> bool:
        return bool(self.success)

    def __repr__(self) -> str:
        fields = self._repr_fields()
        return f"{self._repr_head()}{', ' + fields if fields else ''})"

    def _repr_head(self) -> str:
        """``Name(success``, ``Name(success: <reason>`` or ``Name(failure: <reason>``."""
        word = "success" if self.success else "failure"
        note = f": {self.reason}" if self.reason else ""
        return f"{type(self).__name__}({word}{note}"

    def _repr_fields(self) -> str:
        """What follows the header: by default every public field but ``success`` and ``reason``."""
        return ", ".join(
            f"{field.name}={getattr(self, field.name)!r}"
            for field in dataclasses.fields(self)  # type: ignore[arg-type]
            if field.repr and field.name not in ("success", "reason") and field.name[0] != "_"
        )


class InlierCount:
    """Mixin of the results with an ``inlier_mask`` field (bool, shape (N,)).

    ``num_inliers`` counts the mask; the repr fields read ``inliers=<count>/<N>``.
    Listed before :class:`Result` among the bases.
    """

    __slots__ = ()

    inlier_mask: np.ndarray

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def _repr_fields(self) -> str:
        return f"inliers={self.num_inliers}/{self.inlier_mask.size}"
