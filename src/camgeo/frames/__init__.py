"""Named frames and the poses between them (``FrameGraph``).

Lives here: the graph of frames. Not here: the poses themselves
(``camgeo.lie``) and axis conventions between software packages
(``camgeo.conventions``).
"""

from camgeo.frames.graph import FrameGraph, FrameLoop, InconsistentFramesWarning

__all__ = ["FrameGraph", "FrameLoop", "InconsistentFramesWarning"]
