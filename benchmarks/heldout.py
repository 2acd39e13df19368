"""Models scored on the held-out people of benchmarks/finetune.py's split, by kind of photo.

    python -m benchmarks.heldout                                  # the bundled models
    python -m benchmarks.heldout faceapi+minixception my.pt       # any names, files or ensembles

The held-out side (HELD_OUT of the people, SPLIT_SEED) of faces-dev, and of faces-extra when it
is beside it; each photo's biggest YuNet face, cropped as training does. Parts: faces-dev,
its LFW-style photos, its film stills, faces-extra, all. 7-class and valence accuracy. The
fine-tuned models are scored by their held-out twins (benchmarks/models): the shipped
``faceapi-ft`` and ``minixception-ft`` were trained on everyone, these people included.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from app.training.data import Sample, read_folder
from benchmarks.faces import LFW_NAME
from benchmarks.finetune import held_out_folders
from benchmarks.shared import HELDOUT_DEFAULT, faces_dev, use_heldout_models

MODELS = ("minixception", "minixception-ft-heldout", "faceapi", "faceapi-ft-heldout", HELDOUT_DEFAULT)


def parts(dev: list[Sample], extra: list[Sample]) -> dict[str, list[Sample]]:
    out = {
        "faces-dev": dev,
        "lfw-style": [s for s in dev if LFW_NAME.search(s.path.stem)],
        "film-stills": [s for s in dev if not LFW_NAME.search(s.path.stem)],
    }
    if extra:
        out["faces-extra"] = extra
    out["all"] = dev + extra
    return out


def main() -> None:
    from app.cli.faces import evaluate_model_on_faces

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", nargs="*", default=list(MODELS))
    parser.add_argument("--faces", type=Path, default=faces_dev())
    args = parser.parse_args()
    use_heldout_models()
    extra_dir = args.faces.parent / "faces-extra"
    with tempfile.TemporaryDirectory() as tmp:
        _, test, test_extra = held_out_folders(
            args.faces, Path(tmp), extra_dir if (extra_dir / "labels.csv").is_file() else None
        )
        extra = read_folder(test_extra).samples if test_extra is not None else []
        groups = parts(read_folder(test).samples, extra)
        print(f"{'model':<28}" + "".join(f"{f'{k} ({len(v)})':>22}" for k, v in groups.items()))
        for model in args.models:
            cells = []
            for samples in groups.values():
                scores, _ = evaluate_model_on_faces(model, [s.path for s in samples], [s.label for s in samples])
                cells.append(f"{scores.accuracy:.1%} / {scores.valence_accuracy:.1%}")
            print(f"{model:<28}" + "".join(f"{c:>22}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
