"""The readers on frames of three origins: the simulated cell, reward.synth, and images nobody on the team made
(gymnasium's card pictures, Pillow's bundled font, random layouts). The one rule everywhere: an identity read
is one the image really shows; anything else is unknown."""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np
import pytest

from reward.readers import Candidate, IdentityReader, check_image
from reward.synth import LAYOUT_REGIONS, render_frame

pages = lambda ids: [Candidate(i, "page") for i in ids]  # noqa: E731


def test_page_numbers_on_stress_frames_are_right_or_unknown(reader: IdentityReader) -> None:
    rng = np.random.default_rng(11)
    right = 0
    for i in range(12):
        p = int(rng.integers(1, 250))
        ids = [str(p + k) for k in range(5)]
        truth = ids[int(rng.integers(0, 4))]
        layout = list(LAYOUT_REGIONS)[i % 3]
        f = render_frame(
            truth,
            "page",
            ("book", "coated_paper", "plastic_paper")[i % 3],
            rng,
            tilt_deg=float(rng.uniform(0, 60)),
            layout=layout,
            distractors=ids,
        )  # type: ignore[arg-type]
        r = reader.read([f.image], pages(ids), f.region)
        assert r.identity in (None, truth), (i, truth, r)
        right += r.identity == truth
    assert right >= 9


def test_a_candidate_in_the_body_text_is_not_a_page_number(reader: IdentityReader) -> None:
    """The page shows 41 in the margin; the body holds lines that are only '42': the answer is 41 or unknown."""
    img = np.full((480, 640, 3), 235, np.uint8)
    for k, y in enumerate(range(40, 330, 26)):
        text = "42" if k % 4 == 1 else "the results of each trial were measured 42 times"
        cv2.putText(img, text, (30, y), cv2.FONT_HERSHEY_DUPLEX, 0.6, (30, 30, 30), 1, cv2.LINE_AA)
    cv2.putText(img, "41", (560, 440), cv2.FONT_HERSHEY_DUPLEX, 0.9, (30, 30, 30), 2, cv2.LINE_AA)
    r = reader.read([img], pages(["41", "42", "43"]))
    assert r.identity in (None, "41")
    covered = img.copy()
    cv2.rectangle(covered, (540, 400), (640, 480), (200, 200, 200), -1)  # a finger over the page number
    assert reader.read([covered], pages(["41", "42", "43"])).identity is None


def test_qr_codes_warped_and_blurred(reader: IdentityReader) -> None:
    rng = np.random.default_rng(5)
    got = 0
    for i in range(10):
        ids = [f"fab-{i}:{k:04d}" for k in range(4)]
        f = render_frame(ids[i % 4], "qr", "fabric_booklet", rng, tilt_deg=float(rng.uniform(0, 50)))
        r = reader.read([f.image], [Candidate(x, "qr") for x in ids])
        assert r.identity in (None, ids[i % 4])
        got += r.identity == ids[i % 4]
        other = reader.read([f.image], [Candidate(f"fab-{i}:9999", "qr")])
        assert other.identity is None  # a decoded code that is not expected is unknown, never a match
    assert got >= 8


def test_two_expected_codes_in_view_is_unknown(reader: IdentityReader) -> None:
    import segno

    canvas = np.full((480, 640, 3), 200, np.uint8)
    for x, payload in ((40, "s:0001"), (360, "s:0002")):
        buf = io.BytesIO()
        segno.make_qr(payload).save(buf, kind="png", scale=8, border=4)
        code = cv2.imdecode(np.frombuffer(buf.getvalue(), np.uint8), cv2.IMREAD_COLOR)
        canvas[100 : 100 + code.shape[0], x : x + code.shape[1]] = code
    r = reader.read([canvas], [Candidate("s:0001", "qr"), Candidate("s:0002", "qr")])
    assert r.identity is None and "several" in r.detail


def test_simulated_cell_frames(reader: IdentityReader) -> None:
    from hardware.factory import CellConfig
    from hardware.sim.trials import SimTrials, random_coarse
    from hardware.sim.world import SimConfig
    from reward.sim_stacks import sim_stack_record

    rng = np.random.default_rng(2)
    for material in ("book", "winter_fabric", "hybrid_fabric"):
        cfg = SimConfig(seed=4, material=material, tilt_deg=30.0)
        rec = sim_stack_record(CellConfig(sim=cfg), "t")
        with SimTrials(cfg, cell_id="t", render=True) as run:
            for _ in range(3):
                k = run.world.layer_index
                res = run.scripted(random_coarse(rng), height="depth")
                shown = res.episode.identity
                assert res.after is not None and shown is not None
                cands = [Candidate(x.identity, x.kind) for x in rec.layers[k : k + 5]]
                r = reader.read([res.after.color], cands, rec.page_region, rec.qr_region)
                assert r.identity == shown, (material, shown, r.detail)


def _gym_images() -> Path:
    import gymnasium

    return Path(gymnasium.__file__).parent / "envs" / "toy_text" / "img" / "blackjack"


def test_foreign_pictures_never_give_a_wrong_identity(reader: IdentityReader) -> None:
    """gymnasium's playing cards show their rank twice, once upside down (6 and 9!): the reader may name the
    rank or nothing, never a neighbouring candidate."""
    folder = _gym_images()
    if not folder.is_dir():
        pytest.skip("gymnasium's card pictures are not installed")
    for rank in "23456789":
        for suit in "CH":
            card = cv2.imread(str(folder / f"card_{rank}{suit}.png"))
            big = cv2.resize(card, None, fx=3, fy=3, interpolation=cv2.INTER_CUBIC)
            ids = [str(int(rank) + d) for d in (-2, -1, 0, 1, 2, 3) if int(rank) + d > 0]
            r = reader.read([big], pages(ids))
            assert r.identity in (None, rank), (rank, suit, r)
            elsewhere = [i for i in ids if i != rank]
            assert reader.read([big], pages(elsewhere)).identity is None


def test_pillow_font_and_random_layouts(reader: IdentityReader) -> None:
    """Numbers set in Pillow's bundled face at random places and sizes, some rotated: any identity read must be
    one that was drawn, and one that was not drawn is never read."""
    from PIL import Image, ImageDraw, ImageFont

    rng = np.random.default_rng(99)
    for trial in range(6):
        img = Image.new("RGB", (640, 480), tuple(int(c) for c in rng.integers(150, 255, 3)))
        d = ImageDraw.Draw(img)
        drawn = [str(int(v)) for v in rng.integers(1, 60, int(rng.integers(1, 5)))]
        for text in drawn:
            font = ImageFont.load_default(size=int(rng.integers(18, 60)))
            d.text((int(rng.integers(0, 520)), int(rng.integers(0, 420))), text, fill=(20, 20, 20), font=font)
        arr = cv2.cvtColor(np.asarray(img), cv2.COLOR_RGB2BGR)
        if trial % 2:
            arr = cv2.rotate(arr, cv2.ROTATE_180)
        # 60-69 are never drawn, but an upside-down 19 looks like 61 and 06 like 90
        not_drawn = [str(v) for v in range(60, 70)]
        r = reader.read([arr], pages(drawn + not_drawn))
        assert r.identity is None or r.identity in drawn, (trial, drawn, r)


def test_bad_images_are_refused() -> None:
    with pytest.raises(ValueError, match="uint8"):
        check_image(np.zeros((100, 100, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        check_image(np.zeros((100, 100, 4), np.uint8))
    with pytest.raises(ValueError, match="each side"):
        check_image(np.zeros((10, 640, 3), np.uint8))
    assert check_image(np.zeros((100, 120), np.uint8)).shape == (100, 120, 3)


def test_blank_and_noise_frames_are_unknown(reader: IdentityReader) -> None:
    rng = np.random.default_rng(0)
    for img in (np.full((480, 640, 3), 128, np.uint8), rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)):
        r = reader.read([img], [*pages(["1", "2", "3"]), Candidate("x:0001", "qr")])
        assert r.identity is None


def test_frames_vote(reader: IdentityReader) -> None:
    rng = np.random.default_rng(3)
    f = render_frame("17", "page", "book", rng, tilt_deg=0.0, layout="footer_outer")
    blank = np.full_like(f.image, 230)
    one = reader.read([f.image], pages(["16", "17", "18"]), f.region)
    both = reader.read([blank, f.image], pages(["16", "17", "18"]), f.region)
    assert one.identity == "17" and both.identity == "17"  # a frame that reads nothing abstains


def test_photographs_and_plots_from_matplotlib(reader: IdentityReader) -> None:
    """matplotlib's sample photographs (no numbers in them) and a chart it draws itself, whose tick labels are
    isolated numbers: nothing that is not in the picture is ever read."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = Path(matplotlib.get_data_path()) / "sample_data"
    for name in ("grace_hopper.jpg", "Minduka_Present_Blue_Pack.png"):
        photo = cv2.imread(str(data / name))
        if photo is None:
            continue
        h, w = photo.shape[:2]
        tilt = cv2.getPerspectiveTransform(
            np.float32([[0, 0], [w, 0], [w, h], [0, h]]),
            np.float32([[w * 0.1, h * 0.05], [w * 0.95, 0], [w, h], [0, h * 0.9]]),
        )
        warped = cv2.warpPerspective(photo, tilt, (w, h))
        cv2.rectangle(warped, (w // 3, 0), (w // 3 + 40, h // 2), (190, 190, 190), -1)  # a finger
        for img in (photo, warped):
            r = reader.read([img], [*pages([str(v) for v in range(1, 40)]), Candidate("stack:0001", "qr")])
            assert r.identity is None, (name, r)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
    ax.plot(range(11), [v * v for v in range(11)])
    ax.set_xticks(range(0, 11, 2))
    ax.set_yticks([0, 25, 50, 75, 100])
    fig.canvas.draw()
    chart = cv2.cvtColor(np.asarray(fig.canvas.buffer_rgba())[..., :3], cv2.COLOR_RGB2BGR)
    plt.close(fig)
    shown = {"0", "2", "4", "6", "8", "10", "25", "50", "75", "100"}
    assert reader.read([chart], pages(["11", "12", "13", "14"])).identity is None
    r = reader.read([chart], pages(["3", "4", "5"]))
    assert r.identity in (None, "4"), r
    r = reader.read([chart], pages(["6", "7", "8"]))  # two of them on the axis: several visible
    assert r.identity is None or r.identity in shown, r


def _page_with_head(head_pitches: float, head: str, title: bool = True) -> np.ndarray:
    """Body lines one pitch (30 px) apart from y = 150, across the page, and ``head`` that many pitches above
    the first line, at the right margin, with a running head's title at the left of its line."""
    img = np.full((480, 640, 3), 232, np.uint8)
    font = cv2.FONT_HERSHEY_DUPLEX
    for y in range(150, 450, 30):
        cv2.putText(
            img,
            "the grasp lifts one layer of the stack and so on",
            (40, y),
            font,
            0.9,
            (30,) * 3,
            1,
            cv2.LINE_AA,
        )
    y = int(150 - head_pitches * 30)
    if title:
        cv2.putText(img, "CHAPTER 3  RESULTS", (40, y), font, 0.6, (30,) * 3, 1, cv2.LINE_AA)
    cv2.putText(img, head, (560, y), font, 0.8, (30,) * 3, 1, cv2.LINE_AA)
    return img


def test_a_running_head_number_a_little_above_the_body_is_read(reader: IdentityReader) -> None:
    """Heads sit closer to the body than its line gap would allow, but further than one line pitch."""
    r = reader.read([_page_with_head(1.2, "18", title=False)], pages(["16", "17", "18"]))
    assert r.identity == "18", r


def test_a_number_one_pitch_above_the_body_is_body_text(reader: IdentityReader) -> None:
    """A number where the body's first line would be (its words hidden) is not a running head's number."""
    r = reader.read([_page_with_head(1.0, "18", title=False)], pages(["16", "17", "18"]))
    assert r.identity is None, r


def _tilted(img: np.ndarray) -> np.ndarray:
    """The page seen at a slant, its top edge further from the camera: the body's line pitch shrinks towards
    the top, so the view's median pitch is larger than the pitch where the running head is."""
    h, w = img.shape[:2]
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    dst = np.float32([[w * 0.2, h * 0.12], [w * 0.8, h * 0.12], [w, h], [0, h]])
    return cv2.warpPerspective(img, cv2.getPerspectiveTransform(src, dst), (w, h), borderValue=(90, 90, 90))


def test_a_running_head_on_a_tilted_page_is_judged_by_the_pitch_where_it_is(reader: IdentityReader) -> None:
    """Its distance from the body is counted in the body's pitch beside it, not the view's median."""
    r = reader.read([_tilted(_page_with_head(1.3, "18"))], pages(["16", "17", "18"]))
    assert r.identity == "18", r
    r = reader.read([_tilted(_page_with_head(1.0, "18", title=False))], pages(["16", "17", "18"]))
    assert r.identity is None, r


def test_the_lenient_detector_keeps_boxes_of_soft_text(reader: IdentityReader) -> None:
    """Defocus lowers the detector's scores: the lenient thresholds (a second chance) keep the lines that the
    defaults drop; on sharp text both find the same boxes."""
    engine = reader.page.engine
    sharp = _page_with_head(2.0, "18")
    assert len(engine.detect(sharp, lenient=True)) == len(engine.detect(sharp))
    soft = cv2.GaussianBlur(sharp, (0, 0), 3.0)
    assert len(engine.detect(soft, lenient=True)) > len(engine.detect(soft))
