"""Classical segmentation (support plane, colour, GrabCut) and the Segment Anything backend."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from actor.slip.data import KINDS, random_spec, render, sim_book_scene, synthetic_scene
from actor.slip.segment import ClassicalSegmenter, SegmentationError, Segmenter, SegmenterConfig
from hardware.camera.base import RGBDFrame


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


@pytest.mark.parametrize("kind", KINDS)
def test_classical_segmenter_finds_each_kind(kind: str) -> None:
    seg = ClassicalSegmenter()
    assert isinstance(seg, Segmenter)
    rng = np.random.default_rng(11)
    for _ in range(2):
        sc = render(random_spec(kind, rng), rng)
        assert _iou(seg.segment(sc.frame), sc.mask) > 0.95


def test_classical_segmenter_on_the_simulated_cell_and_on_a_thin_layer() -> None:
    rng = np.random.default_rng(2)
    sc = sim_book_scene(rng, 3)
    assert _iou(ClassicalSegmenter().segment(sc.frame), sc.mask) > 0.95
    # a bag 0.5 mm high is invisible to depth: colour and GrabCut carry it
    spec = random_spec("bag", rng)
    from dataclasses import replace

    thin = render(replace(spec, top_mm=0.3), rng)
    assert _iou(ClassicalSegmenter().segment(thin.frame), thin.mask) > 0.9


def test_the_same_frame_always_gives_the_same_mask() -> None:
    # GrabCut draws its k-means start from OpenCV's global RNG; unseeded, these frames' masks moved by up to
    # 800 px between calls, and the slip bench's two paths then disagreed on masks, not on the network
    seg = ClassicalSegmenter()
    scenes = [synthetic_scene(np.random.default_rng([20_000, i]), 20_000 + i, KINDS) for i in (2, 9, 14)]
    first = [seg.segment(sc.frame) for sc in scenes]
    for _ in range(2):
        for sc, mask in zip(scenes[::-1], first[::-1], strict=True):
            assert np.array_equal(seg.segment(sc.frame), mask)


def test_empty_table_is_no_object() -> None:
    rng = np.random.default_rng(0)
    sc = render(random_spec("book", rng), rng)
    color = np.clip(np.array([70, 75, 80]) + rng.integers(-8, 9, size=(480, 640, 1)), 0, 255).astype(np.uint8)
    depth = (0.4 + rng.standard_normal((480, 640)) * 0.001).astype(np.float32)
    with pytest.raises(SegmentationError):
        ClassicalSegmenter().segment(RGBDFrame(color, depth, sc.frame.intrinsics, 0.0))


def test_sam_needs_a_local_checkpoint(tmp_path: Path) -> None:
    from actor.slip.segment import SamSegmenter

    with pytest.raises(ValueError, match="sam_checkpoint"):
        SamSegmenter(SegmenterConfig(kind="sam"))
    with pytest.raises(FileNotFoundError):
        SamSegmenter(SegmenterConfig(kind="sam", sam_checkpoint=tmp_path / "missing.pth"))


@pytest.mark.skipif(
    not os.environ.get("LTDOM_SAM_CHECKPOINT"), reason="set LTDOM_SAM_CHECKPOINT to a local SAM .pth"
)
def test_sam_segmenter_with_a_local_checkpoint() -> None:
    from actor.slip.segment import SamSegmenter

    cfg = SegmenterConfig(
        kind="sam",
        sam_checkpoint=Path(os.environ["LTDOM_SAM_CHECKPOINT"]),
        sam_model_type=os.environ.get("LTDOM_SAM_MODEL_TYPE", "vit_b"),  # type: ignore[arg-type]
    )
    seg = SamSegmenter(cfg)
    rng = np.random.default_rng(4)
    sc = render(random_spec("book", rng), rng)
    assert _iou(seg.segment(sc.frame), sc.mask) > 0.9


def test_sam_backend_runs_a_small_sam_through_the_predictor() -> None:
    """The predictor path (with the torchvision stand-in) on a tiny randomly initialised SAM: shapes only."""
    from actor.slip.segment import _torchvision_shim

    _torchvision_shim()
    pytest.importorskip("segment_anything.modeling", reason="the [sam] extra is not installed")
    import torch
    from segment_anything.modeling import ImageEncoderViT, MaskDecoder, PromptEncoder, Sam, TwoWayTransformer

    from actor.slip.segment import SamSegmenter

    torch.manual_seed(0)
    dim = 32
    model = Sam(
        image_encoder=ImageEncoderViT(
            img_size=1024, patch_size=64, embed_dim=dim, depth=1, num_heads=2, out_chans=dim, window_size=4
        ),
        prompt_encoder=PromptEncoder(
            embed_dim=dim, image_embedding_size=(16, 16), input_image_size=(1024, 1024), mask_in_chans=8
        ),
        mask_decoder=MaskDecoder(
            num_multimask_outputs=3,
            transformer=TwoWayTransformer(depth=1, embedding_dim=dim, mlp_dim=64, num_heads=2),
            transformer_dim=dim,
            iou_head_depth=1,
            iou_head_hidden_dim=16,
        ),
    )
    seg = SamSegmenter(SegmenterConfig(kind="sam", min_area_px=1), model=model)
    rng = np.random.default_rng(5)
    sc = render(random_spec("book", rng), rng)
    try:
        mask = seg.segment(sc.frame)
    except SegmentationError:
        return  # random weights may find nothing; the path ran end to end
    assert mask.shape == sc.mask.shape and mask.dtype == bool
