"""Per-face emotion classifiers. The only pipeline package that imports torch.

- :mod:`.minixception`: the FER2013 mini-Xception (64x64 gray) and BatchNorm folding;
- :mod:`.vggface`: VGG-Face with the paper's head (224x224 RGB), trained from the VGG-Face port;
- :mod:`.faceapi`: the face-api.js expression network (112x112 RGB, square-padded);
- :mod:`.runtime`: preprocessing, batching, model files and :func:`make_classifier`.
"""

from app.pipeline.classify.faceapi import FACEAPI_LABELS, FaceApiExpressionNet, load_faceapi
from app.pipeline.classify.minixception import MiniXception, fold_batchnorm
from app.pipeline.classify.runtime import (
    ARCHS,
    MODEL_FORMAT,
    PREPROCESS,
    TorchEmotionClassifier,
    _prepare,
    make_classifier,
    padded_batch,
    save_model,
)
from app.pipeline.classify.vggface import VGGFACE_MEAN_RGB, VGGFace

__all__ = [
    "ARCHS",
    "FACEAPI_LABELS",
    "MODEL_FORMAT",
    "PREPROCESS",
    "VGGFACE_MEAN_RGB",
    "FaceApiExpressionNet",
    "MiniXception",
    "TorchEmotionClassifier",
    "VGGFace",
    "_prepare",
    "fold_batchnorm",
    "load_faceapi",
    "make_classifier",
    "padded_batch",
    "save_model",
]
