"""Training augmentation: what a robot's camera does to a face, and how the engine crops it there.

Dataset photos are face crops framed by a photographer; in a video frame the engine cuts the
detector's bare box out of a scene (``frame_crop_margin`` 0): a tighter window, often tilted, that
may reach past the head into whatever is behind it. :func:`scene_crop` shows a training crop that
way, :func:`augment` adds distance, blur, compression and light.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.pipeline.types import Image


def augment(crop: Image, rng: np.random.Generator, scene_p: float = 0.0, noise_p: float = 0.0) -> Image:
    """What a robot's camera does to faces: with probability ``scene_p`` the crop as cut from a
    video frame (:func:`scene_crop`), else crop jitter (scale and shift) and tilt; then mirror,
    distance (down to 14-60 px and back up), blur, sensor noise (probability ``noise_p``), JPEG
    artefacts, light. The shape is kept."""
    h, w = crop.shape[:2]
    if scene_p and rng.random() < scene_p:
        out = scene_crop(crop, rng)
    else:
        scale = rng.uniform(0.85, 1.1)
        angle = rng.uniform(-12, 12)
        m = cv2.getRotationMatrix2D(
            (w / 2 + rng.uniform(-0.06, 0.06) * w, h / 2 + rng.uniform(-0.06, 0.06) * h), angle, scale
        )
        out = cv2.warpAffine(crop, m, (w, h), borderMode=cv2.BORDER_REFLECT)
    if rng.random() < 0.5:
        out = cv2.flip(out, 1)
    if rng.random() < 0.5:
        side = int(rng.uniform(14, 60))
        small = cv2.resize(out, (side, max(1, side * h // w)), interpolation=cv2.INTER_AREA)
        out = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.5, 1.8))
    if noise_p and rng.random() < noise_p:
        noise = rng.normal(0, rng.uniform(2, 8), out.shape)
        out = np.clip(out + noise, 0, 255).astype(np.uint8)
    if rng.random() < 0.4:
        ok, jpeg = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.uniform(15, 70))])
        decoded = cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED) if ok else None
        if decoded is not None:
            out = decoded
    return cv2.convertScaleAbs(out, alpha=rng.uniform(0.7, 1.3), beta=rng.uniform(-25, 25))


def scene_crop(crop: Image, rng: np.random.Generator) -> Image:
    """The crop as the engine cuts it from a video frame, at the crop's size: the photo set in a
    random scene and tilted (up to ±20°), then a detector-like window around its centre, 0.75-1.05
    of its width and 0.85-1.15 of its height (shifted up to 6%) — beyond the photo's edges, the
    scene shows."""
    h, w = crop.shape[:2]
    pad = max(h, w) // 2
    canvas = _scene(h + 2 * pad, w + 2 * pad, crop.ndim, rng)
    canvas[pad : pad + h, pad : pad + w] = crop
    mask = np.zeros(canvas.shape[:2], np.uint8)
    mask[pad : pad + h, pad : pad + w] = 255
    cx, cy = pad + w / 2, pad + h / 2
    m = cv2.getRotationMatrix2D((cx, cy), float(rng.uniform(-20, 20)), 1.0)
    size = (canvas.shape[1], canvas.shape[0])
    rotated = cv2.warpAffine(canvas, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    inside = cv2.warpAffine(mask, m, size, flags=cv2.INTER_NEAREST) > 127
    scene = _scene(canvas.shape[0], canvas.shape[1], crop.ndim, rng)
    scene[inside] = rotated[inside]
    bw, bh = w * rng.uniform(0.75, 1.05), h * rng.uniform(0.85, 1.15)
    x0 = int(round(cx - bw / 2 + rng.uniform(-0.06, 0.06) * w))
    y0 = int(round(cy - bh / 2 + rng.uniform(-0.06, 0.06) * h))
    window = scene[max(0, y0) : y0 + int(round(bh)), max(0, x0) : x0 + int(round(bw))]
    return cv2.resize(window, (w, h), interpolation=cv2.INTER_AREA if bw > w else cv2.INTER_LINEAR)


def _scene(h: int, w: int, ndim: int, rng: np.random.Generator) -> Image:
    """Something behind a face: a smooth two-colour gradient with a few boxes of other colours."""
    channels = 3 if ndim == 3 else 1
    a, b = rng.integers(0, 256, channels), rng.integers(0, 256, channels)
    t = np.linspace(0.0, 1.0, w if rng.random() < 0.5 else h)[:, None]
    ramp = (a + (b - a) * t).astype(np.uint8)
    bg = np.ascontiguousarray(
        np.broadcast_to(ramp[None, :, :], (h, w, channels))
        if len(ramp) == w
        else np.broadcast_to(ramp[:, None, :], (h, w, channels))
    )
    for _ in range(int(rng.integers(0, 4))):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        colour = tuple(int(c) for c in rng.integers(0, 256, channels))
        cv2.rectangle(bg, (x, y), (x + int(rng.integers(4, w)), y + int(rng.integers(4, h))), colour, -1)
    return bg if channels == 3 else bg[:, :, 0]
