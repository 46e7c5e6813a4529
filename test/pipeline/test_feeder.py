"""FrameFeeder: the one frame admission of the node and `cropweed process` (ROS-free, rosbags messages)."""
from __future__ import annotations

import dataclasses

import numpy as np

from cropweed_ros import codec
from cropweed_ros.codec import InputIssue
from cropweed_ros.pipeline.feeder import Admitted, FeederConfig, FrameFeeder, Rejected
from cropweed_ros.types import CameraModel, Pose2D

CAM = CameraModel(8, 6, 10.0, 10.0, 3.5, 2.5)
T0 = 1_462_871_945_078_000_123  # ns, not representable as float seconds
IMG = np.arange(6 * 8 * 4, dtype=np.uint8).reshape(6, 8, 4)


def _info(ns: int = T0) -> object:
    return codec.camera_info_msg(CAM, ns, "cam")


def _img(ns: int) -> object:
    return codec.rgbn_msg(IMG, ns, "cam")


def test_admits_in_order_with_exact_stamps() -> None:
    f = FrameFeeder()
    assert f.on_image(_img(T0)) == []  # waits for the first CameraInfo
    (ev,) = f.on_camera_info(_info())
    assert isinstance(ev, Admitted) and ev.stamp_ns == T0 and ev.camera == CAM
    np.testing.assert_array_equal(ev.image, IMG)
    (ev,) = f.on_image(_img(T0 + 1))
    assert isinstance(ev, Admitted) and ev.stamp_ns == T0 + 1  # one nanosecond later is later
    assert f.frames_in == 2 and f.admitted == 2 and not f.counts


def test_rejections_by_kind() -> None:
    f = FrameFeeder(FeederConfig(max_image_pixels=100))
    f.on_camera_info(_info())
    f.on_image(_img(T0))
    cases = {
        InputIssue.DUPLICATE: _img(T0),
        InputIssue.STAMP_ORDER: _img(T0 - 1000),
        InputIssue.ENCODING: dataclasses.replace(_img(T0 + 5), encoding="yuv422"),
        InputIssue.SIZE: dataclasses.replace(_img(T0 + 6), data=np.zeros(5, np.uint8)),
        InputIssue.TOO_LARGE: dataclasses.replace(_img(T0 + 7), width=200, height=100, step=800),
        InputIssue.CAMERA_MISMATCH: codec.rgbn_msg(IMG[:3], T0 + 8, "cam"),
    }
    for issue, msg in cases.items():
        (ev,) = f.on_image(msg)
        assert isinstance(ev, Rejected) and ev.issue is issue, (issue, ev)
        assert ev.topic == "/camera/rgbn/image_raw" and ev.stamp_ns is not None
    (ev,) = f.on_camera_info(dataclasses.replace(_info(), k=np.zeros(9)))
    assert isinstance(ev, Rejected) and ev.issue is InputIssue.CAMERA_INFO and f.camera == CAM  # kept the good one
    bad_odom = codec.odometry_msg(Pose2D(1.0, 0, 0, 0))
    bad_odom.pose.pose.position.x = float("nan")
    assert isinstance(f.on_odometry(bad_odom), Rejected)
    assert sum(f.counts.values()) == len(cases) + 2
    (ev,) = f.on_image(_img(T0 + 10))  # and the next good frame is admitted
    assert isinstance(ev, Admitted)


def test_restart_is_admitted_and_flagged() -> None:
    f = FrameFeeder()
    f.on_camera_info(_info())
    f.on_image(_img(T0))
    (ev,) = f.on_image(_img(T0 - 5 * codec.NS))  # more than restart_s back: a bag loop
    assert isinstance(ev, Admitted) and ev.restart and f.restarts == 1


def test_camera_info_matched_by_stamp_then_by_size() -> None:
    f = FrameFeeder()
    f.on_camera_info(_info(T0))
    assert isinstance(f.on_image(_img(T0))[0], Admitted)
    big = CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5)
    f.on_camera_info(codec.camera_info_msg(big, T0 + 10, "cam"))  # one odd image's CameraInfo ...
    (ev,) = f.on_image(codec.rgbn_msg(np.zeros((12, 16, 4), np.uint8), T0 + 10, "cam"))
    assert isinstance(ev, Admitted) and ev.camera == big
    (ev,) = f.on_image(_img(T0 + 20))  # ... does not reject the next normal frame: the newest of its size
    assert isinstance(ev, Admitted) and ev.camera == CAM, ev
    other = dataclasses.replace(CAM, fx=11.0)
    f.on_camera_info(codec.camera_info_msg(other, T0 + 40, "cam"))
    f.on_camera_info(codec.camera_info_msg(CAM, T0 + 50, "cam"))
    (ev,) = f.on_image(_img(T0 + 40))  # the image's own stamp first
    assert isinstance(ev, Admitted) and ev.camera == other
    (ev,) = f.on_image(codec.rgbn_msg(IMG[:3], T0 + 60, "cam"))  # no CameraInfo of its size
    assert isinstance(ev, Rejected) and ev.issue is InputIssue.CAMERA_MISMATCH and "CameraInfo says 8x6" in ev.message


def _odom(ns: int) -> object:
    return codec.odometry_msg(Pose2D(ns / codec.NS, 0.0, 0.0, 0.0), ns=ns)


def test_a_wild_stamp_is_rejected_and_moves_nothing() -> None:
    f = FrameFeeder()
    f.on_camera_info(_info())
    f.on_odometry(_odom(T0))
    (ev,) = f.on_image(_img(T0))
    assert isinstance(ev, Admitted)
    (ev,) = f.on_image(_img(T0 + 1000 * codec.NS))  # 1000 s beyond the odometry and the last frame
    assert isinstance(ev, Rejected) and ev.issue is InputIssue.STAMP_JUMP, ev
    assert "1000.000 s beyond the latest odometry's" in ev.message
    (ev,) = f.on_image(_img(T0 + codec.NS // 10))  # the next good frame: no restart, no stamp_order
    assert isinstance(ev, Admitted) and not ev.restart and f.restarts == 0
    assert f.counts == {InputIssue.STAMP_JUMP: 1}


def test_stamps_that_keep_their_pace_pass_without_odometry_or_with_lagging_odometry() -> None:
    f = FrameFeeder()
    f.on_camera_info(_info())
    for k in range(3):  # no odometry at all: nothing to check against
        assert isinstance(f.on_image(_img(T0 + k * 1000 * codec.NS))[0], Admitted)
    f.on_odometry(_odom(T0 + 2000 * codec.NS))
    for k in range(1, 12):  # the odometry stops; frames at their pace go on (0.5 s apart)
        (ev,) = f.on_image(_img(T0 + 2000 * codec.NS + k * codec.NS // 2))
        assert isinstance(ev, Admitted), ev
    # a camera clock that really jumped: the first frame is rejected, the one after it follows it
    (ev,) = f.on_image(_img(T0 + 3000 * codec.NS))
    assert isinstance(ev, Rejected) and ev.issue is InputIssue.STAMP_JUMP
    (ev,) = f.on_image(_img(T0 + 3000 * codec.NS + codec.NS // 2))
    assert isinstance(ev, Admitted) and not ev.restart


def test_pairing_within_tolerance_and_unpaired() -> None:
    f = FrameFeeder(FeederConfig(input_mode="separate", pair_tolerance_s=0.005))
    f.on_camera_info(codec.camera_info_msg(CAM, T0, "cam"))
    rgb = codec.image_msg(IMG[..., :3], "rgb8", T0, "cam")
    nir = codec.image_msg(IMG[..., 3], "mono8", T0 + 3_000_000, "cam")  # 3 ms apart: a pair
    assert f.on_rgb(rgb) == []
    (ev,) = f.on_nir(nir)
    assert isinstance(ev, Admitted) and ev.stamp_ns == T0
    np.testing.assert_array_equal(ev.image, IMG)
    lone = codec.image_msg(IMG[..., :3], "rgb8", T0 + 100_000_000, "cam")
    assert f.on_rgb(lone) == []
    late = codec.image_msg(IMG[..., 3], "mono8", T0 + 200_000_000, "cam")
    rgb2 = codec.image_msg(IMG[..., :3], "rgb8", T0 + 200_000_000, "cam")
    f.on_nir(late)
    events = f.on_rgb(rgb2)  # completes a pair: the older lone rgb can no longer pair
    assert [type(e).__name__ for e in events] == ["Rejected", "Admitted"], events
    assert events[0].issue is InputIssue.UNPAIRED and events[0].stamp_ns == T0 + 100_000_000  # type: ignore[union-attr]
    assert f.on_rgb(codec.image_msg(IMG[..., :3], "rgb8", T0 + 300_000_000, "cam")) == []
    (left,) = f.finish()  # the stream ended: the last rgb never got its nir
    assert isinstance(left, Rejected) and left.issue is InputIssue.UNPAIRED
    assert f.counts[InputIssue.UNPAIRED] == 2
