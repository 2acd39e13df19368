"""Where the files shipped with the package live (``app/assets``, found through ``importlib.resources``)."""

from __future__ import annotations

from pathlib import Path

from app.resources import assets_dir

ASSETS = assets_dir()
#: YuNet (libfacedetection) with a free input size: the published yunet_s_640_640.onnx with its
#: declared shapes freed, weights untouched (scripts/yunet_dynamic.py)
YUNET_MODEL = ASSETS / "models" / "yunet_s.onnx"
MINIXCEPTION_WEIGHTS = ASSETS / "models" / "fer_minixception.pt"
#: mini-Xception with its head fine-tuned on all of faces-dev (benchmarks/finetune.py --everyone);
#: half the default ensemble
MINIXCEPTION_FT = ASSETS / "models" / "minixception_ft.pt"
#: the face-api.js expression network, the whole of it fine-tuned on all of faces-dev + faces-extra
#: (benchmarks/finetune.py --backbone faceapi --full --everyone)
FACEAPI_FT = ASSETS / "models" / "faceapi_ft.pt"
#: an emotion head on the face recognition network's first layers (app/pipeline/classify/facerec.py),
#: fitted on all of faces-dev + faces-extra seen as video frames (benchmarks/frhead.py --everyone)
FACEREC_FT = ASSETS / "models" / "facerec_ft.pt"
#: the face-api.js expression network as published (tfjs manifest + uint8-quantised weights)
FACEAPI_MANIFEST = ASSETS / "models" / "face_expression_model-weights_manifest.json"
#: face-api.js's face recognition network (dlib's ResNet, 128-d descriptors), its weights quantised
#: to int8 in shards of under 2 MB: face_recognition_int8.1.npz, .2.npz, ... (scripts/convert_face_recognition.py)
FACE_RECOGNITION_WEIGHTS = ASSETS / "models" / "face_recognition_int8"
#: the demo `serve --demo` loads: a robot walking up to three groups (scripts/make_demo.py)
DEMO_VIDEO = ASSETS / "demo" / "walkthrough.mp4"


def haar_cascade() -> Path:
    import cv2

    return Path(cv2.data.haarcascades) / "haarcascade_frontalface_default.xml"  # type: ignore[attr-defined]
