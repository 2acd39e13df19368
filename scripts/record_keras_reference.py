"""Record the original Keras model's outputs on fixture faces (run once, in a throwaway venv).

    python -m venv /tmp/tfenv && /tmp/tfenv/bin/pip install tensorflow-cpu tf-keras h5py pillow
    /tmp/tfenv/bin/python scripts/record_keras_reference.py ../shared tests/fixtures/keras_reference.npz

The npz holds the 64x64 grayscale inputs (uint8) and the Keras softmax outputs; the test
``tests/pipeline/test_classify.py`` checks the torch port against them.
"""

import csv
import sys
from pathlib import Path

import numpy as np
from PIL import Image

shared, out = Path(sys.argv[1]), Path(sys.argv[2])
import tf_keras  # noqa: E402  (Keras 2 loader for the legacy HDF5 file)

model = tf_keras.models.load_model(shared / "models/fer-minixception/emotion_model.hdf5", compile=False)
with open(shared / "data/faces-dev/labels.csv") as f:
    rows = list(csv.DictReader(f))
picked, seen = [], set()
for row in rows:  # one photo of each label
    if row["emotion"] not in seen:
        seen.add(row["emotion"])
        picked.append(row["image"])
faces = []
for name in picked:
    img = Image.open(shared / "data/faces-dev/images" / name).convert("L")
    w, h = img.size
    img = img.crop((w // 4, h // 5, 3 * w // 4, 4 * h // 5)).resize((64, 64), Image.BILINEAR)
    faces.append(np.asarray(img, dtype=np.uint8))
rng = np.random.default_rng(0)
faces += [rng.integers(0, 256, (64, 64), dtype=np.uint8) for _ in range(2)]
inputs = np.stack(faces)
x = (inputs.astype(np.float32) / 255.0 - 0.5) * 2.0
probs = model.predict(x[..., None], verbose=0)
np.savez_compressed(out, inputs=inputs, probs=probs.astype(np.float64), names=np.array(picked + ["noise0", "noise1"]))
print(out, inputs.shape, probs.argmax(1))
