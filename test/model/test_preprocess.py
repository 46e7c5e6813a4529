from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from cropweed_ros.imageops import resize_area
from cropweed_ros.model.preprocess import Preprocess


def _reference(img: np.ndarray, clip: float = 3.0) -> np.ndarray:
    """Independent numpy/OpenCV version of Sec. III-B, channel by channel."""
    out = np.empty(img.shape, np.float64)
    for c in range(img.shape[2]):
        ch = cv2.GaussianBlur(img[:, :, c].astype(np.float64), (5, 5), 1.0,
                              borderType=cv2.BORDER_REFLECT_101)
        z = (ch - ch.mean()) / (ch.std() + 1e-6)
        out[:, :, c] = np.clip(z / clip, -1, 1)
    return out


@pytest.mark.parametrize("shape", [(48, 64, 4), (37, 53, 3), (96, 128, 4)])
def test_matches_opencv_reference(shape: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, shape).astype(np.uint8)
    img[10:20, 10:20] = 250  # a bright "plant" gives a skewed distribution
    ref = _reference(img)
    got = Preprocess(shape[2])(torch.from_numpy(img).permute(2, 0, 1)[None].float())
    np.testing.assert_allclose(got[0].permute(1, 2, 0).numpy(), ref, atol=2e-5)


def test_range_and_zero_centre() -> None:
    img = torch.rand(2, 4, 40, 40) * 255
    out = Preprocess(4)(img)
    assert out.min() >= -1 and out.max() <= 1
    assert out.mean(dim=(2, 3)).abs().max() < 0.02


def test_invariant_to_gain_and_offset() -> None:
    """Per-image standardisation removes lighting gain/offset (why the paper preprocesses)."""
    img = torch.rand(1, 4, 32, 32) * 100
    pre = Preprocess(4)
    torch.testing.assert_close(pre(img), pre(img * 2.0 + 30.0), atol=1e-4, rtol=0)


def test_constant_channel_is_zero() -> None:
    out = Preprocess(1)(torch.full((1, 1, 16, 16), 80.0))
    assert torch.all(out == 0)


def test_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="odd"):
        Preprocess(4, size=4)
    with pytest.raises(ValueError, match="positive"):
        Preprocess(4, sigma=0.0)


def test_resize_area_is_inter_area_up_to_the_window_edges() -> None:
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur(rng.integers(0, 256, (966, 1296, 4), dtype=np.uint8), (7, 7), 2.0)
    assert resize_area(img, 1296, 966) is img
    ref = cv2.resize(img, (128, 96), interpolation=cv2.INTER_AREA)
    out = resize_area(img, 128, 96)  # halved once (648x483), then area-resized
    assert out.shape == ref.shape and out.dtype == np.uint8
    diff = np.abs(out.astype(int) - ref.astype(int))
    assert diff.max() <= 4 and diff.mean() < 0.5
    # less than 4x left in an axis, or an odd side: plain INTER_AREA
    for src, size in (((384, 512, 4), (256, 192)), ((483, 648, 4), (128, 96))):
        im = img[:src[0], :src[1]].copy()
        np.testing.assert_array_equal(resize_area(im, *size), cv2.resize(im, size, interpolation=cv2.INTER_AREA))


def test_labels_from_probs_is_the_argmax_of_bilinear_probabilities() -> None:
    from cropweed_ros.imageops import labels_from_probs
    gen = torch.Generator().manual_seed(3)
    probs = torch.softmax(4 * torch.randn(3, 24, 32, generator=gen), 0)
    assert np.array_equal(labels_from_probs(probs.numpy(), 32, 24), probs.argmax(0).numpy())
    for w, h in ((128, 96), (1296, 966), (50, 30)):
        up = torch.nn.functional.interpolate(probs[None], size=(h, w), mode="bilinear", align_corners=False)[0]
        ref = up.argmax(0).numpy()
        out = labels_from_probs(probs.numpy(), w, h)
        assert out.shape == (h, w) and out.dtype == np.uint8
        # equal except where two classes are within the 1/255 quantisation of each other
        top2 = torch.topk(up, 2, dim=0).values
        clear = (top2[0] - top2[1]).numpy() > 2.0 / 255
        np.testing.assert_array_equal(out[clear], ref[clear])
        assert (out == ref).mean() > 0.99


def test_labels_from_probs_keeps_a_thin_structure_that_nearest_labels_turn_into_blocks() -> None:
    """A diagonal line of crop one model pixel wide: bilinear probabilities give a line of about
    the same width at 4x, nearest-neighbour labels give a staircase of 4x4 blocks."""
    from cropweed_ros.imageops import labels_from_probs
    probs = np.zeros((3, 16, 16), np.float32)
    probs[0] = 1.0
    for i in range(16):
        probs[:, i, i] = (0.0, 1.0, 0.0)
    near = cv2.resize(probs.argmax(0).astype(np.uint8), (64, 64), interpolation=cv2.INTER_NEAREST)
    smooth = labels_from_probs(probs, 64, 64)
    assert (near == 1).sum() == 16 * 16
    assert 0.5 * 16 * 16 < (smooth == 1).sum() < 16 * 16
