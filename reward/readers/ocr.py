"""Text detection and recognition with the PP-OCRv4 models that ship inside the rapidocr-onnxruntime wheel,
plus CTC scoring of given strings, so that a reading can be constrained to the identities the registry expects.

Nothing is downloaded: the ONNX files and the character table come from the installed package. The package's
own pipeline (angle classifier, sorting, whole-image defaults) is bypassed; only its detector and its model
files are used.
"""

from __future__ import annotations

import math
import threading
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np

#: The recogniser's input height; crops are resized to it.
REC_HEIGHT = 48
#: Narrower inputs (a lone digit) give the recogniser too few time steps: it then misreads, e.g. 2 as N.
MIN_REC_WIDTH = 160


def _package_root() -> Path:
    import rapidocr_onnxruntime

    return Path(rapidocr_onnxruntime.__file__).resolve().parent


@dataclass(frozen=True)
class TextBox:
    """One detected text region: its quadrilateral (clockwise from top-left, frame pixels)."""

    quad: np.ndarray  # (4, 2) float32

    @cached_property
    def width(self) -> float:
        q = self.quad
        return float(max(np.linalg.norm(q[0] - q[1]), np.linalg.norm(q[3] - q[2])))

    @cached_property
    def height(self) -> float:
        q = self.quad
        return float(max(np.linalg.norm(q[0] - q[3]), np.linalg.norm(q[1] - q[2])))

    @cached_property
    def centre(self) -> tuple[float, float]:
        c = self.quad.mean(axis=0)
        return float(c[0]), float(c[1])

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """The bounding rectangle (x0, y0, x1, y1)."""
        lo, hi = self.quad.min(axis=0), self.quad.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


@dataclass(frozen=True)
class Recognition:
    """The recogniser's output for one crop: per-step class probabilities and the greedy text."""

    probs: np.ndarray  # (T, C) float32, softmax over the model's classes (0 = CTC blank)
    text: str  # greedy decode, NFKC-normalised
    char_probs: tuple[float, ...]  # probability of each emitted character
    char_steps: tuple[int, ...]  # time step at which each character was emitted


class OcrEngine:
    """Detector and recogniser sessions, loaded once (about a second) and shared; thread-safe."""

    def __init__(self, threads: int = 2, det_max_side: int = 640) -> None:
        import onnxruntime as ort
        import yaml
        from rapidocr_onnxruntime.ch_ppocr_det.utils import DBPostProcess

        root = _package_root()
        cfg: dict[str, Any] = yaml.safe_load((root / "config.yaml").read_text())
        opts = ort.SessionOptions()
        opts.log_severity_level = 4
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # on a shared 2-core machine spinning worker threads slow every process down, this one included
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")

        def session(rel: str) -> Any:
            return ort.InferenceSession(
                str(root / rel), sess_options=opts, providers=["CPUExecutionProvider"]
            )

        self._det = session(cfg["Det"]["model_path"])
        self._post = DBPostProcess(
            thresh=0.3, box_thresh=0.5, max_candidates=1000, unclip_ratio=1.6, use_dilation=True
        )
        # for second chances: blurred or faint text gives the detector's map lower scores everywhere, so
        # boxes that the defaults drop are kept (a box is only a place to read; what it says is judged alone)
        self._lenient = DBPostProcess(
            thresh=0.2, box_thresh=0.35, max_candidates=1000, unclip_ratio=1.6, use_dilation=True
        )
        self._rec = session(cfg["Rec"]["model_path"])
        meta = self._rec.get_modelmeta().custom_metadata_map
        chars = meta["character"].splitlines()
        # CTC classes: 0 is the blank, then the model's table, then a space (the training-time layout)
        self.classes: list[str] = ["", *(unicodedata.normalize("NFKC", c) for c in chars), " "]
        self._det_input = self._det.get_inputs()[0].name
        self._input = self._rec.get_inputs()[0].name
        self._lock = threading.Lock()
        self.det_max_side = det_max_side
        self._fold_cache: dict[str, np.ndarray] = {}

    # -- detection
    def detect(self, image: np.ndarray, max_side: int | None = None, lenient: bool = False) -> list[TextBox]:
        """Text quadrilaterals (clockwise from top-left) in a BGR image, found at most ``max_side`` pixels;
        ``lenient`` keeps boxes of lower detector scores (soft text)."""
        h, w = image.shape[:2]
        limit = max_side or self.det_max_side
        ratio = min(1.0, limit / max(h, w))
        rh, rw = max(32, round(h * ratio / 32) * 32), max(32, round(w * ratio / 32) * 32)
        x = cv2.resize(image, (rw, rh)).astype(np.float32)
        x = ((x / 255.0 - 0.5) / 0.5).astype(np.float32).transpose(2, 0, 1)[None]
        with self._lock:
            pred = self._det.run(None, {self._det_input: x})[0]
        boxes, _ = (self._lenient if lenient else self._post)(pred, (h, w))
        out = []
        for b in boxes:
            q = _clockwise(np.asarray(b, dtype=np.float32))
            q[:, 0] = np.clip(q[:, 0], 0, w - 1)
            q[:, 1] = np.clip(q[:, 1], 0, h - 1)
            if np.linalg.norm(q[0] - q[1]) > 3 and np.linalg.norm(q[0] - q[3]) > 3:
                out.append(TextBox(q))
        return out

    # -- recognition
    @staticmethod
    def crop(image: np.ndarray, quad: np.ndarray, pad: float = 0.0) -> np.ndarray:
        """Rectify a quadrilateral to an upright crop (perspective warp), optionally padded by ``pad`` heights."""
        q = np.asarray(quad, dtype=np.float32).copy()
        if pad:
            c = q.mean(axis=0)
            h = float(max(np.linalg.norm(q[0] - q[3]), np.linalg.norm(q[1] - q[2])))
            w = float(max(np.linalg.norm(q[0] - q[1]), np.linalg.norm(q[3] - q[2])))
            ux = (q[1] - q[0]) / max(np.linalg.norm(q[1] - q[0]), 1e-6)
            uy = (q[3] - q[0]) / max(np.linalg.norm(q[3] - q[0]), 1e-6)
            sx, sy = (w / 2 + pad * h) / max(w / 2, 1e-6), (h / 2 + pad * h) / max(h / 2, 1e-6)
            rel = q - c
            q = c + np.outer(rel @ ux, ux) * sx + np.outer(rel @ uy, uy) * sy
        w = max(4, round(max(np.linalg.norm(q[0] - q[1]), np.linalg.norm(q[3] - q[2]))))
        h = max(4, round(max(np.linalg.norm(q[0] - q[3]), np.linalg.norm(q[1] - q[2]))))
        dst = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float32)
        m = cv2.getPerspectiveTransform(q.astype(np.float32), dst)
        return cv2.warpPerspective(image, m, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)

    def recognize(self, crops: Sequence[np.ndarray], batch: int = 8) -> list[Recognition]:
        """Run the recogniser on upright BGR crops, in batches of similar aspect (less padding)."""
        ratios = [c.shape[1] / max(c.shape[0], 1) for c in crops]
        out: list[Recognition | None] = [None] * len(crops)
        order = sorted(range(len(crops)), key=lambda i: ratios[i])
        for start in range(0, len(order), batch):
            group = order[start : start + batch]
            width = max(math.ceil(REC_HEIGHT * max(ratios[i] for i in group)), MIN_REC_WIDTH)
            x = np.zeros((len(group), 3, REC_HEIGHT, width), dtype=np.float32)
            for j, i in enumerate(group):
                w = min(width, max(1, math.ceil(REC_HEIGHT * ratios[i])))
                img = cv2.resize(crops[i], (w, REC_HEIGHT)).astype(np.float32)
                x[j, :, :, :w] = (img.transpose(2, 0, 1) / 255.0 - 0.5) / 0.5
            with self._lock:
                probs = self._rec.run(None, {self._input: x})[0]
            for j, i in enumerate(group):
                steps = math.ceil(probs.shape[1] * min(1.0, REC_HEIGHT * ratios[i] / width)) + 1
                out[i] = self._greedy(probs[j], steps)
        return [r for r in out if r is not None]

    def _greedy(self, probs: np.ndarray, steps: int) -> Recognition:
        p = probs[: max(1, min(steps, probs.shape[0]))]
        idx = p.argmax(axis=1)
        text: list[str] = []
        cps: list[float] = []
        where: list[int] = []
        prev = -1
        for t, k in enumerate(idx):
            if k != prev and k != 0:
                text.append(self.classes[k] if k < len(self.classes) else "")
                cps.append(float(p[t, k]))
                where.append(t)
            prev = int(k)
        return Recognition(p.astype(np.float32), "".join(text), tuple(cps), tuple(where))

    # -- scoring given strings
    def alphabet_matrix(self, alphabet: str) -> np.ndarray:
        """(C, len(alphabet) + 2) 0/1 matrix folding the model's classes onto blank, the alphabet, other."""
        cache = self._fold_cache
        if alphabet not in cache:
            m = np.zeros((len(self.classes), len(alphabet) + 2), dtype=np.float32)
            m[0, 0] = 1.0
            for k, ch in enumerate(self.classes[1:], start=1):
                j = alphabet.find(ch) if len(ch) == 1 else -1
                m[k, 1 + j if j >= 0 else len(alphabet) + 1] = 1.0
            cache[alphabet] = m
        return cache[alphabet]


def _clockwise(pts: np.ndarray) -> np.ndarray:
    """Order four points top-left, top-right, bottom-right, bottom-left (text upright within 45 degrees)."""
    xs = pts[np.argsort(pts[:, 0])]
    left, right = xs[:2][np.argsort(xs[:2, 1])], xs[2:][np.argsort(xs[2:, 1])]
    return np.array([left[0], right[0], right[1], left[1]], dtype=np.float32)


def ctc_log_prob(logp: np.ndarray, labels: Sequence[int], blank: int = 0) -> float:
    """log P(labels | x) under CTC, by the forward algorithm over (T, A) log-probabilities."""
    t_len = logp.shape[0]
    ext = [blank]
    for lab in labels:
        ext += [lab, blank]
    s = len(ext)
    if t_len == 0 or (len(labels) and t_len < len(labels)):
        return -math.inf
    ext_a = np.array(ext)
    skip = np.zeros(s, dtype=bool)
    for i in range(2, s):
        skip[i] = ext[i] != blank and ext[i] != ext[i - 2]
    alpha = np.full(s, -np.inf)
    alpha[0] = logp[0, blank]
    if s > 1:
        alpha[1] = logp[0, ext[1]]
    for t in range(1, t_len):
        a1 = np.concatenate([[-np.inf], alpha[:-1]])
        a2 = np.where(skip, np.concatenate([[-np.inf, -np.inf], alpha[:-2]]), -np.inf)
        alpha = np.logaddexp(np.logaddexp(alpha, a1), a2) + logp[t, ext_a]
    return float(np.logaddexp(alpha[-1], alpha[-2]) if s > 1 else alpha[-1])


def neighbours(word: str, alphabet: str) -> Iterable[str]:
    """Every string one substitution, deletion or insertion (over ``alphabet``) away from ``word``."""
    seen = {word}
    for i in range(len(word)):
        for ch in alphabet:
            if ch != word[i]:
                seen.add(word[:i] + ch + word[i + 1 :])
        if len(word) > 1:
            seen.add(word[:i] + word[i + 1 :])
    for i in range(len(word) + 1):
        for ch in alphabet:
            seen.add(word[:i] + ch + word[i:])
    seen.discard(word)
    seen.discard("")
    return sorted(seen)
