"""FrameGraph: shortest paths, inverted edges, errors, and an outside-in tracking scene."""

import warnings

import numpy as np
import pytest

from camgeo import FrameGraph, Pose
from camgeo.frames import FrameLoop, InconsistentFramesWarning
from camgeo.testing import (
    assert_pose_close,
    look_at,
    pinhole_intrinsics,
    project_pinhole,
    random_pose,
)


def test_pose_composes_along_a_path_and_inverts_backward_edges(rng):
    a_from_b, b_from_c, d_from_c = (random_pose(rng) for _ in range(3))
    graph = FrameGraph()
    graph.add("a", "b", a_from_b)
    graph.add("b", "c", b_from_c)
    graph.add("d", "c", d_from_c)
    expected = a_from_b @ b_from_c @ d_from_c.inverse()
    assert_pose_close(graph.pose("a", "d"), expected.with_frames(("a", "d")), trans_atol=1e-12)
    assert_pose_close(
        graph.pose("d", "a"), expected.inverse().with_frames(("d", "a")), trans_atol=1e-12
    )
    assert graph.path("a", "d") == ["d", "c", "b", "a"]
    assert graph.pose("c", "c").frames == ("c", "c")


def test_shortest_path_is_used(rng):
    graph = FrameGraph()
    long_way = [random_pose(rng) for _ in range(3)]
    graph.add("a", "x", long_way[0])
    graph.add("x", "y", long_way[1])
    graph.add("y", "b", long_way[2])
    direct = random_pose(rng)
    graph.add("a", "b", direct)
    assert graph.path("a", "b") == ["b", "a"]
    with pytest.warns(InconsistentFramesWarning, match="two paths between these frames disagree"):
        assert_pose_close(graph.pose("a", "b"), direct.with_frames(("a", "b")))


def test_replacing_an_edge_updates_both_directions(rng):
    graph = FrameGraph()
    graph.add("world", "marker", random_pose(rng))
    moved = random_pose(rng)
    graph.add("world", "marker", moved)
    assert_pose_close(
        graph.pose("marker", "world"), moved.inverse().with_frames(("marker", "world"))
    )


def test_errors_name_the_frames(rng):
    graph = FrameGraph()
    graph.add("world", "cam", random_pose(rng))
    graph.add("tool", "tip", random_pose(rng))
    with pytest.raises(ValueError, match="unknown frame 'nowhere'.*'world'"):
        graph.pose("nowhere", "cam")
    with pytest.raises(ValueError, match="'tip' is not connected to frame 'cam'"):
        graph.pose("tip", "cam")
    with pytest.raises(ValueError, match="world_from_cam.*cam_from_world"):
        graph.add("world", "cam", Pose.identity(frames=("cam", "world")))
    with pytest.raises(ValueError, match="differ"):
        graph.add("a", "a", Pose.identity())
    with pytest.raises(TypeError, match="to_from must be a Pose"):
        graph.add("a", "b", np.eye(4))
    graph.remove("tool", "tip")
    assert "tip" not in graph and "tool" not in graph


def test_outside_in_tracking_lands_on_the_direct_pixels(rng):
    """A world camera tracks a marker on the user's camera and a marker on a tool.

    The tool tip and a target must land in the user's camera image on the pixels
    that a direct computation from the ground-truth scene gives.
    """
    # Ground truth, all in the world frame.
    world_from_tracker = look_at([0.0, -3.0, 2.0], [0.0, 0.0, 0.0]).inverse()
    cam_from_world = look_at([1.5, 1.5, 1.0], [0.0, 0.0, 0.2])
    world_from_cam = cam_from_world.inverse()
    cam_marker_from_cam = random_pose(rng, max_angle_rad=0.3, translation_scale=0.05)
    world_from_tool = Pose.from_rvec_tvec([0.2, -0.4, 1.0], [0.1, 0.2, 0.3]).with_frames(
        ("world", "tool")
    )
    tool_marker_from_tool = random_pose(rng, max_angle_rad=0.5, translation_scale=0.05)
    tip_in_tool = np.array([0.0, 0.0, 0.15])
    tool_from_tip = Pose(np.eye(3), tip_in_tool)
    target_world = np.array([[0.1, -0.1, 0.0]])

    # What the tracker measures: the poses of the two markers in its own frame.
    tracker_from_world = world_from_tracker.inverse()
    tracker_from_cam_marker = (
        tracker_from_world.with_frames(None)
        @ world_from_cam.with_frames(None)
        @ cam_marker_from_cam.inverse()
    )
    tracker_from_tool_marker = (
        tracker_from_world.with_frames(None)
        @ world_from_tool.with_frames(None)
        @ tool_marker_from_tool.inverse()
    )

    graph = FrameGraph()
    graph.add("world", "tracker", world_from_tracker.with_frames(None))
    graph.add("tracker", "cam_marker", tracker_from_cam_marker)
    graph.add("cam_marker", "cam", cam_marker_from_cam)  # hand-eye calibration
    graph.add("tracker", "tool_marker", tracker_from_tool_marker)
    graph.add("tool_marker", "tool", tool_marker_from_tool)  # tool calibration
    graph.add("tool", "tool_tip", tool_from_tip)

    K = pinhole_intrinsics(600.0, (640, 480))
    tip_pixels, tip_valid = project_pinhole(graph.apply("cam", "tool_tip", np.zeros((1, 3))), K)
    target_pixels, target_valid = project_pinhole(graph.apply("cam", "world", target_world), K)

    direct_tip = cam_from_world.apply(world_from_tool.apply(tip_in_tool[None]))
    direct_tip_pixels, _ = project_pinhole(direct_tip, K)
    direct_target_pixels, _ = project_pinhole(cam_from_world.apply(target_world), K)
    assert tip_valid.all() and target_valid.all()
    np.testing.assert_allclose(tip_pixels, direct_tip_pixels, atol=1e-9)
    np.testing.assert_allclose(target_pixels, direct_target_pixels, atol=1e-9)
    assert graph.pose("cam", "tool_tip").frames == ("cam", "tool_tip")
    # Both land inside the image: the scene is what it claims to be.
    assert np.all((tip_pixels >= 0) & (tip_pixels < [640, 480]))


def _chain(rng, names):
    graph = FrameGraph()
    poses = {}
    for to_frame, from_frame in zip(names, names[1:], strict=False):
        poses[(to_frame, from_frame)] = random_pose(rng)
        graph.add(to_frame, from_frame, poses[(to_frame, from_frame)])
    return graph, poses


def test_edges_of_batch_shapes_that_do_not_broadcast_are_named(rng):
    """Issue 14: a chain of edges batched (2,) and (3,) gave a raw broadcasting error."""
    graph = FrameGraph()
    graph.add("world", "robot", Pose.exp(rng.normal(size=(2, 6))))
    graph.add("robot", "cam", Pose.exp(rng.normal(size=(3, 6))))
    graph.add("cam", "tip", Pose.exp(rng.normal(size=(3, 6))))
    with pytest.raises(
        ValueError,
        match=r"world_from_robot has batch shape \(2,\), which does not broadcast with "
        r"robot_from_cam's batch shape \(3,\)",
    ):
        graph.pose("world", "cam")
    assert graph.pose("robot", "tip").shape == (3,)  # edges that do broadcast still compose


def test_check_consistency_reports_the_loops_that_disagree(rng):
    """Issue 14: a loop inconsistent by 7.55 m silently used the direct edge."""
    graph, poses = _chain(rng, ["world", "base", "arm", "cam"])
    world_from_cam = poses[("world", "base")] @ poses[("base", "arm")] @ poses[("arm", "cam")]
    graph.add("world", "cam", world_from_cam)
    assert graph.check_consistency() == ()
    graph.add("tool", "tip", random_pose(rng))  # a separate tree: no loop
    off = Pose.exp([7.55, 0.0, 0.0, 0.0, 0.0, 0.02])  # (translation, rotation)
    graph.add("world", "cam", world_from_cam @ off)
    (loop,) = graph.check_consistency()
    assert isinstance(loop, FrameLoop)
    assert set(loop.frames) == {"world", "base", "arm", "cam"} and len(loop.frames) == 4
    assert loop.rotation_error_rad == pytest.approx(0.02, rel=1e-9)
    assert loop.translation_error > 7.0
    assert "->" in repr(loop) and "rotation error 0.02 rad" in repr(loop)
    assert graph.check_consistency(rot_atol_rad=0.1, trans_atol=10.0) == ()
    with pytest.warns(InconsistentFramesWarning, match=r"by 0.02 rad and .* around the loop"):
        graph.pose("world", "cam")
    with pytest.warns(InconsistentFramesWarning):
        graph.pose("base", "cam")  # tree path base -> world -> cam or base -> arm -> cam
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        graph.pose("tool", "tip")  # not on the loop: no warning
    graph.add("world", "cam", world_from_cam)  # the measurement fixed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        graph.pose("world", "cam")
    assert graph.check_consistency() == ()


def test_check_consistency_finds_every_independent_loop(rng):
    graph, poses = _chain(rng, ["a", "b", "c", "d", "e"])
    a_from = {"a": Pose.identity()}
    for to_frame, from_frame in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "e")]:
        a_from[from_frame] = a_from[to_frame] @ poses[(to_frame, from_frame)].with_frames(None)
    graph.add("a", "c", a_from["c"])
    graph.add("b", "e", a_from["b"].inverse() @ a_from["e"])
    graph.add("a", "e", a_from["e"])
    assert graph.check_consistency() == ()  # three independent loops, all consistent
    graph.add("c", "d", poses[("c", "d")] @ Pose.exp([0.0, 0.0, 0.0, 0.1, 0.0, 0.0]))
    loops = graph.check_consistency()
    assert loops and all({"c", "d"} <= set(loop.frames) for loop in loops)
    errors = [loop.rotation_error_rad for loop in loops]
    assert errors == sorted(errors, reverse=True) and errors[0] == pytest.approx(0.1, rel=1e-9)
    graph.add("c", "d", poses[("c", "d")])
    assert graph.check_consistency() == ()
    with pytest.raises(ValueError, match="rot_atol_rad must be >= 0"):
        graph.check_consistency(rot_atol_rad=-1.0)
