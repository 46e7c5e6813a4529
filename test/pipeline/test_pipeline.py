from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
import torch
from pipeline_helpers import ALONG, CAMERA, MOUNT, make_frame

from cropweed_ros.config import from_dict
from cropweed_ros.errors import ConfigError, InputError
from cropweed_ros.imageops import resize_area
from cropweed_ros.model.inference import ModelRunner, StepResult
from cropweed_ros.pipeline.pipeline import FrameWarning, Pipeline, PipelineConfig
from cropweed_ros.types import CameraModel, CameraMount, ClassId, Pose2D


def _pose(i: int, step: float, t0: float = 0.0) -> Pose2D:
    return Pose2D(t0 + i * 0.1, i * step, 0.0, 0.0, vx=step * 10)


def _small(img: np.ndarray) -> np.ndarray:
    return resize_area(img, 64, 48)


def test_end_to_end_mask_shape_and_determinism(tiny_runner: ModelRunner) -> None:
    runs = []
    for _ in range(2):
        pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
        runs.append([pipe.process(make_frame(i, i * 0.1, _pose(i, ALONG / 2))) for i in range(4)])
    for a, b in zip(*runs, strict=True):
        assert a.labels.shape == (CAMERA.height, CAMERA.width) and a.labels.dtype == np.uint8
        assert set(np.unique(a.labels)) <= {0, 1, 2}
        assert a.input_size == (64, 48) and a.probs.shape == (3, 48, 64)
        np.testing.assert_array_equal(a.labels, b.labels)
        assert [t.id for t in a.targets] == [t.id for t in b.targets]
        assert a.total_ms >= a.model_ms > 0
    assert [r.keyframe for r in runs[0]] == [True, False, True, False]
    assert [r.history_fill for r in runs[0]] == [0, 1, 1, 2]
    assert pipe.counters.frames == 4 and pipe.counters.keyframes == 2


@pytest.mark.parametrize("step_frac", [1.0, 0.5])
def test_cached_equals_full_recomputation(tiny_runner: ModelRunner, step_frac: float) -> None:
    """Each result equals runner.full() over the keyframes it saw (oldest padded) + the current frame."""
    pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
    s = tiny_runner.seq_len
    keyframes: list[np.ndarray] = []
    for i in range(6):
        frame = make_frame(i, i * 0.1, _pose(i, ALONG * step_frac))
        res = pipe.process(frame)
        img = _small(frame.image)
        past = keyframes[-(s - 1):]
        seq = [(past[0] if past else img)] * (s - 1 - len(past)) + past + [img]
        torch.testing.assert_close(res.probs, tiny_runner.full(seq), rtol=1e-4, atol=1e-5)
        if res.keyframe:
            keyframes.append(img)
    assert len(keyframes) == (6 if step_frac == 1.0 else 3)


@pytest.mark.parametrize("step_frac", [1.25, 0.5])
def test_sequential_model_gets_the_keyframes_history(step_frac: float) -> None:
    """A sequential model in the pipeline: each result equals a full recomputation over the keyframes
    it saw (non-keyframes included)."""
    from pipeline_helpers import tiny_meta

    from cropweed_ros.model.artifact import DeployModule
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    runner = ModelRunner(DeployModule(SequentialFCN(cfg)).eval(), tiny_meta(cfg))
    pipe = Pipeline(runner, PipelineConfig(mount=MOUNT))
    keyframes: list[np.ndarray] = []
    for i in range(7):
        pose = _pose(i, ALONG * step_frac)
        frame = make_frame(i, i * 0.1, pose)
        res = pipe.process(frame)
        img = _small(frame.image)
        imgs = keyframes[-2:]
        # padding repeats the oldest frame, or the current one without history
        imgs = [imgs[0]] * (2 - len(imgs)) + imgs if imgs else [img, img]
        torch.testing.assert_close(res.probs, runner.full([*imgs, img]), rtol=1e-4, atol=1e-5)
        if res.keyframe:
            keyframes.append(img)
    assert len(keyframes) == (7 if step_frac > 1 else 4)


class _FixedRunner(ModelRunner):
    """Returns fixed probabilities: the target logic on a known mask, without a trained model."""

    probs: np.ndarray

    def step(self, image: np.ndarray, past_codes: Sequence[torch.Tensor]) -> StepResult:
        return StepResult(self.probs, torch.zeros(1, 2, 12, 16))


def _fixed_runner(tiny_runner: ModelRunner) -> _FixedRunner:
    runner = _FixedRunner(tiny_runner.module, tiny_runner.meta)
    labels = np.zeros((48, 64), np.uint8)
    labels[10:14, 10:14] = ClassId.WEED  # far from any crop
    labels[30:34, 40:44] = ClassId.WEED  # touching the crop
    labels[30:40, 44:54] = ClassId.CROP
    probs = np.zeros((3, 48, 64), np.float32)
    for c in range(3):
        probs[c] = labels == c
    runner.probs = probs
    return runner


@pytest.mark.parametrize("withhold", [True, False])
def test_near_crop_targets_withheld(tiny_runner: ModelRunner, withhold: bool) -> None:
    pipe = Pipeline(_fixed_runner(tiny_runner), PipelineConfig(mount=MOUNT, withhold_near_crop=withhold))
    res = pipe.process(make_frame(0, 0.0, _pose(0, 0.0)))
    assert res.withheld == 1
    if withhold:
        assert len(res.targets) == 1 and not res.targets[0].near_crop
        assert res.targets[0].u == pytest.approx(23.5) and res.targets[0].v == pytest.approx(23.5)
    else:
        assert sorted(t.near_crop for t in res.targets) == [False, True]
    # the same weeds in the next frame (robot standing still) keep their ids
    again = pipe.process(make_frame(1, 0.1, _pose(1, 0.0)))
    assert {t.id for t in again.targets} == {t.id for t in res.targets}
    assert all(t.hits == 2 for t in again.targets)


def test_no_pose_and_stale_frames_give_mask_only(tiny_runner: ModelRunner) -> None:
    pipe = Pipeline(_fixed_runner(tiny_runner), PipelineConfig(mount=MOUNT, max_latency_s=0.5))
    res = pipe.process(make_frame(0, 1.0, None))
    assert res.targets == () and res.labels.shape == (96, 128) and res.pose is None
    assert res.warnings[0].kind is FrameWarning.NO_POSE and "no odometry pose" in res.warnings[0].message
    stale = pipe.process(make_frame(1, 2.0, _pose(20, 0.0)), now=2.8)
    assert stale.targets == () and stale.warnings[0].kind is FrameWarning.STALE
    assert "0.800 s old" in str(stale.warnings[0])
    fresh = pipe.process(make_frame(2, 3.0, _pose(30, 0.0)), now=3.1)
    assert len(fresh.targets) == 1 and fresh.warnings == ()
    c = pipe.counters
    assert (c.frames_without_pose, c.stale_frames, c.frames) == (1, 1, 3)


def test_pose_from_odometry_and_odom_jump_resets(tiny_runner: ModelRunner) -> None:
    pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
    for i in range(5):
        assert pipe.add_odometry(_pose(i, 0.05)) is None
    res = pipe.process(make_frame(0, 0.25, None))
    assert res.pose is not None and res.pose.x == pytest.approx(0.125) and res.keyframe
    event = pipe.add_odometry(Pose2D(0.5, 10.0, 0.0, 0.0))
    assert event is not None and event.kind == "jump"
    assert pipe.counters.resets == {"odom_jump": 1} and len(pipe.history) == 0


def test_camera_change_and_time_backwards_reset(tiny_runner: ModelRunner) -> None:
    pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
    pipe.process(make_frame(0, 1.0, _pose(0, 0.0)))
    small = CameraModel(64, 48, 53.125, 53.125, 31.5, 23.5)
    res = pipe.process(make_frame(1, 1.1, _pose(1, ALONG), camera=small))
    assert res.input_size == (64, 48) and res.history_fill == 0 and res.labels.shape == (48, 64)
    assert pipe.counters.resets == {"camera_changed": 1}
    res = pipe.process(make_frame(2, 0.5, _pose(2, ALONG), camera=small))
    assert res.history_fill == 0 and pipe.counters.resets["time_backwards"] == 1


def test_wrong_channel_count_is_a_clear_error(tiny_runner: ModelRunner) -> None:
    pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
    with pytest.raises(InputError, match=r"3 channels but the model takes 4 \(R, G, B, NIR\)"):
        pipe.process(make_frame(0, 0.0, None, channels=3))
    assert pipe.counters.errors == {"InputError": 1}
    assert pipe.counters.as_dict()["errors.InputError"] == 1


def test_config_from_dict() -> None:
    cfg = from_dict(PipelineConfig, {"mount": {"height": 0.6, "yaw": 0.1}, "min_weed_area_m2": 1e-4,
                                     "withhold_near_crop": False})
    assert cfg.mount == CameraMount(height=0.6, yaw=0.1) and cfg.targets.min_area_m2 == 1e-4
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(PipelineConfig, {"mount_height": 0.6})
    with pytest.raises(ConfigError, match="overlap_margin"):
        from_dict(PipelineConfig, {"overlap_margin": 1.5})
    with pytest.raises(ConfigError, match="max_latency_s"):
        PipelineConfig(max_latency_s=float("nan"))


def test_odometry_fed_while_the_model_runs(tiny_runner: ModelRunner) -> None:
    """``before_pose`` is called once, after the model step (a conv3d model needs no pose): the
    odometry it feeds gives this frame its pose. An odometry jump fed there resets the history and
    the frame is segmented again without it, as if the jump had come first."""
    pipe = Pipeline(tiny_runner, PipelineConfig(mount=MOUNT))
    calls: list[int] = []
    orig_step = tiny_runner.step

    def feed(poses: list[Pose2D]) -> None:
        calls.append(len(steps))
        for p in poses:
            pipe.add_odometry(p)
    steps: list[int] = []

    def counting_step(*args, **kwargs):  # type: ignore[no-untyped-def]
        steps.append(len(args[1]))  # history length the model saw
        return orig_step(*args, **kwargs)
    tiny_runner.step = counting_step  # type: ignore[method-assign]
    try:
        res = pipe.process(make_frame(0, 0.25, None), before_pose=lambda: feed([_pose(i, 0.05) for i in range(5)]))
        assert calls == [1] and res.pose is not None and res.pose.x == pytest.approx(0.125)
        for k in range(1, 3):
            pipe.process(make_frame(k, 0.25 + 0.1 * k, _pose(k, ALONG)))
        assert len(pipe.history) >= 1
        before = len(steps)
        res = pipe.process(make_frame(5, 0.6, None), before_pose=lambda: feed([Pose2D(0.6, 10.0, 0.0, 0.0)]))
        assert pipe.counters.resets.get("odom_jump") == 1
        assert steps[before] >= 1 and steps[before + 1:] == [0]  # run again without the history
        assert res.history_fill == 0
    finally:
        del tiny_runner.step
