"""Annotation format, preference rules, augmentation and training targets of the slip module."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from actor.slip.data import (
    KINDS,
    Annotation,
    Camera,
    Sample,
    annotate,
    augment,
    default_intrinsics,
    disc_label,
    load_annotations,
    random_spec,
    render,
    save_scene,
)
from actor.slip.geometry import DIRECTIONS_DEG, angle_diff_deg, nearest_rotation
from actor.slip.train import TrainConfig, TrainSet, make_batch, training_pair

REPO = Path(__file__).resolve().parents[2]


def test_committed_annotations_load_with_every_kind_and_the_collar_override() -> None:
    default = load_annotations([REPO / "data/slip/default"])
    assert {s.annotation.kind for s in default} == set(KINDS)
    by_id = {s.scene_id: s for s in default}
    relabelled = {
        s.scene_id: s for s in load_annotations([REPO / "data/slip/default", REPO / "data/slip/collar"])
    }
    assert len(relabelled) == len(by_id)
    shirts = [k for k, s in by_id.items() if s.annotation.kind == "shirt"]
    assert len(shirts) >= 5
    for sid in shirts:
        assert by_id[sid].annotation.preference == "hem"
        assert relabelled[sid].annotation.preference == "collar"
        a, b = by_id[sid].annotation, relabelled[sid].annotation
        assert np.hypot(a.point_uv[0] - b.point_uv[0], a.point_uv[1] - b.point_uv[1]) > 50  # a new place


def test_annotation_round_trip_and_rejections(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    scene = replace(render(random_spec("bag", rng), rng), scene_id="bag_x")
    path = save_scene(tmp_path, scene)
    (s,) = load_annotations([tmp_path])
    assert s.annotation.kind == "bag" and s.annotation.preference == "opening"
    assert np.allclose(s.annotation.point_uv, scene.annotation.point_uv, atol=0.01)
    assert (s.mask == scene.mask).mean() > 0.999

    doc = json.loads(path.read_text())
    doc["point_uv"] = [1.0, 1.0]  # on the table, not on the bag
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="outside the object mask"):
        load_annotations([tmp_path])
    doc["format"] = "something-else"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="not a valid slip annotation"):
        load_annotations([tmp_path])
    with pytest.raises(ValueError, match="no annotation files"):
        load_annotations([tmp_path / "empty"])


@pytest.mark.parametrize("kind", KINDS)
def test_rendered_annotation_lies_on_the_object_in_the_direction_range(kind: str) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        sc = render(random_spec(kind, rng), rng, with_image=False)
        u, v = sc.annotation.point_uv
        assert sc.mask[round(v), round(u)]
        assert min(angle_diff_deg(sc.annotation.direction_deg, d) for d in DIRECTIONS_DEG) <= 7.5 + 1e-9


def test_book_rule_is_the_upper_right_corner_and_collar_differs_from_hem() -> None:
    rng = np.random.default_rng(1)
    spec = replace(random_spec("book", rng), yaw_deg=0.0, centre_xy_m=(0.0, 0.0), size_mm=(200.0, 280.0))
    p, d = annotate(spec)
    assert np.allclose(p, [0.09, 0.13]) and d == 0.0
    shirt = replace(random_spec("shirt", rng), yaw_deg=10.0)
    (ph, dh), (pc, dc) = annotate(shirt, "hem"), annotate(shirt, "collar")
    assert dh == pytest.approx(-35.0) and dc == pytest.approx(55.0)
    assert np.linalg.norm(ph - pc) > 0.1
    with pytest.raises(ValueError, match="no rule"):
        annotate(shirt, "sleeve")


def test_augmentation_moves_mask_point_and_direction_together() -> None:
    rng = np.random.default_rng(5)
    sc = render(random_spec("book", rng), rng, with_image=False)
    sample = Sample("b", sc.mask, sc.annotation)
    for i in range(10):
        out = augment(sample, np.random.default_rng(i))
        u, v = out.annotation.point_uv
        assert out.mask[round(v), round(u)]
        assert -90.0 <= out.annotation.direction_deg <= 80.0
    pancake = render(random_spec("pancake", rng), rng, with_image=False)
    out = augment(Sample("p", pancake.mask, pancake.annotation), np.random.default_rng(0))
    assert out.annotation.direction_deg == 0.0  # a disc is never rotated: its label would contradict itself


def test_a_disc_label_family_matches_the_rule_in_every_direction_even_when_the_view_cuts_the_disc() -> None:
    cam, cut = Camera(default_intrinsics()), 0
    for i in range(40):
        rng = np.random.default_rng([3, i])
        spec = random_spec("pancake", rng)
        sc = render(spec, rng, with_image=False)
        m = sc.mask
        cut += bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
        family = disc_label(sc.mask, sc.annotation)
        for d in DIRECTIONS_DEG:
            p_w, direction = annotate(spec, None, d)
            assert direction == d
            uv = cam.project(p_w[None, :], spec.top_mm / 1000.0)[0]
            assert np.hypot(*(np.asarray(family.point(d)) - uv)) < 1.5
        # the direction-0 member is what the annotation file holds
        assert np.hypot(*(np.asarray(family.point(0.0)) - sc.annotation.point_uv)) < 1.5
    assert cut >= 5  # the fit ignores the image border where it cuts the disc


def test_disc_batches_train_every_rotation_towards_its_member_and_none_where_the_rim_is_unseen() -> None:
    rng = np.random.default_rng(1)
    spec = random_spec("pancake", rng)
    sc = render(replace(spec, centre_xy_m=(0.0, 0.0), size_mm=(150.0, 150.0)), rng, with_image=False)
    lab = disc_label(sc.mask, sc.annotation)
    packed = np.packbits(sc.mask, axis=1)[None]
    row = np.array([[*lab.centre_uv, lab.radius_px, lab.rim_px]], np.float32)
    ts = TrainSet(
        packed, 640, np.array([sc.annotation.point_uv], np.float32), np.zeros(1, np.float32), ["pancake"], row
    )
    cfg = TrainConfig(crop=256)
    peaks = []
    for seed in range(24):
        _, y = make_batch(ts, np.array([0]), cfg, np.random.default_rng(seed))
        peaks.append(float(y.max()))
    assert min(peaks) > 0.5  # whole disc in view: every rotation has a positive target
    # a disc cut by the right border: rotations towards +u have no member in view
    cut = render(replace(spec, centre_xy_m=(0.19, 0.0), size_mm=(150.0, 150.0)), rng, with_image=False)
    assert cut.mask[:, -1].any()
    lab = disc_label(cut.mask, cut.annotation)
    assert not lab.rim_in_view(0.0, 640, 480) and lab.rim_in_view(-90.0, 640, 480)
    _, y0 = training_pair(
        cut.mask,
        lab.point(0.0),
        0.0,
        DIRECTIONS_DEG.index(0.0),
        256,
        np.random.default_rng(0),
        6.0,
        5.0,
        positive=False,
    )
    assert y0.max() == 0.0


def test_training_target_peaks_at_the_annotation_only_near_its_direction() -> None:
    mask = np.zeros((480, 640), bool)
    mask[150:350, 200:450] = True
    ann = Annotation("book", "upper_right", (440.0, 160.0), 0.0)
    k = nearest_rotation(0.0)
    x, y = training_pair(mask, ann.point_uv, 0.0, k, 256, np.random.default_rng(0), 6.0, 8.0)
    assert x.shape == (256, 256) and y.shape == (32, 32)
    assert y.max() > 0.5
    far = DIRECTIONS_DEG.index(-90.0)
    _, y_far = training_pair(mask, ann.point_uv, 0.0, far, 256, np.random.default_rng(0), 6.0, 8.0)
    assert y_far.max() < 1e-3
