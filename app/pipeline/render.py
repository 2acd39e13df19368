"""Pictures of an analysis: annotated key frames (the paper's Figures 1 and 13) and videos."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2

from app.pipeline.privacy import blur_faces
from app.pipeline.types import Analysis, Frame, FrameResult, Image, Scene, Valence

#: BGR colours readable by colour-blind people (Okabe-Ito blue, grey, vermillion); the dashboard
#: uses the same hues.
VALENCE_BGR: dict[Valence | None, tuple[int, int, int]] = {
    Valence.POSITIVE: (178, 114, 0),
    Valence.NEUTRAL: (107, 107, 107),
    Valence.NEGATIVE: (0, 94, 213),
    None: (90, 90, 90),
}


def _text(image: Image, text: str, org: tuple[int, int], color: tuple[int, int, int], scale: float) -> None:
    thickness = max(1, round(scale * 2))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    x, y = org
    cv2.rectangle(image, (x, y - h - base - 2), (x + w + 4, y + 2), color, -1)
    b, g, r = color
    ink = (0, 0, 0) if 0.299 * r + 0.587 * g + 0.114 * b > 110 else (255, 255, 255)  # readable on the label
    cv2.putText(image, text, (x + 2, y - base // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, ink, thickness, cv2.LINE_AA)


def annotate(image: Image, result: FrameResult, scene: Scene | None, *, blur: bool = False) -> Image:
    """A copy of the frame with face boxes, labels, the frame emotion and the scene emotion;
    with ``blur``, every face is blurred beyond recognition first (``privacy.blur_faces``)."""
    out = blur_faces(image, (f.box for f in result.faces)) if blur else image.copy()
    scale = max(0.45, out.shape[0] / 900)
    for face in result.faces:
        b = face.box
        color = VALENCE_BGR[face.valence]
        p0, p1 = (int(b.x), int(b.y)), (int(b.x + b.w), int(b.y + b.h))
        cv2.rectangle(out, p0, p1, color, max(2, round(scale * 3)))
        tag = f"{face.label} {max(face.probs):.0%}" + (f" #{face.track}" if face.track is not None else "")
        _text(out, tag, (p0[0], max(p0[1], 20)), color, scale * 0.8)
    frame_text = f"frame {result.number}: {result.emotion or 'no face'}"
    _text(out, frame_text, (8, int(34 * scale * 1.4)), VALENCE_BGR[result.emotion], scale)
    if scene is not None:
        scene_text = f"scene {scene.number}: {scene.emotion or 'no face'}"
        _text(out, scene_text, (8, int(72 * scale * 1.4)), VALENCE_BGR[scene.emotion], scale)
    return out


def render(
    frames: Iterable[Frame],
    analysis: Analysis,
    *,
    keyframes_dir: Path | None = None,
    video_path: Path | None = None,
    blur: bool = False,
) -> list[Path]:
    """A second pass over the source: key-frame JPEGs (``scene_NNN.jpg``) and/or an annotated video;
    with ``blur``, the faces in both are blurred."""
    by_number = {f.number: f for f in analysis.frames}
    scene_for = {s.key_frame: s for s in analysis.scenes}
    scene_of = analysis.scene_of()
    scenes = {s.number: s for s in analysis.scenes}
    written: list[Path] = []
    writer = None
    if keyframes_dir is not None:
        keyframes_dir.mkdir(parents=True, exist_ok=True)
    try:
        for frame in frames:
            result = by_number.get(frame.number)
            if result is None:
                continue
            scene = scenes.get(scene_of[frame.number - 1])
            if video_path is not None:
                if writer is None:
                    video_path.parent.mkdir(parents=True, exist_ok=True)
                    h, w = frame.image.shape[:2]
                    fps = analysis.source.fps or 10.0
                    writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
                writer.write(annotate(frame.image, result, scene, blur=blur))
            if keyframes_dir is not None and frame.number in scene_for:
                path = keyframes_dir / f"scene_{scene_for[frame.number].number:03d}.jpg"
                cv2.imwrite(str(path), annotate(frame.image, result, scene, blur=blur), [cv2.IMWRITE_JPEG_QUALITY, 88])
                written.append(path)
            elif video_path is None and len(written) == len(analysis.scenes):
                break
    finally:
        if writer is not None:
            writer.release()
    if video_path is not None:
        written.append(video_path)
    return written
