"""Do more training people read unseen people better?  The check behind shipping models trained on everyone.

    python -m benchmarks.everyone                       # face-api network, the shipped recipe (~25 min)
    python -m benchmarks.everyone --backbone minixception --epochs 40

The held-out people of benchmarks/finetune.py's split are cut in two halves by person (A, B; seed
99). The recipe is trained again on the training side plus A, and scored on B against its
held-out twin (benchmarks/models, trained without A): B's photos (faces-dev and faces-extra), each
model alone and in the default ensemble, and walkthroughs made of B's people only (the ensembles,
read by the default method). A gain on B says that people added to training (A holds the film-star
people whose photos are most of the held-out negatives) help the reading of people nobody trained
on; that is the case for training the shipped weights on every person.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from collections import Counter
from pathlib import Path

from app.pipeline.config import PipelineConfig
from app.pipeline.reliability import reliability_path
from app.training.data import Sample, read_folder, split
from app.training.train import TrainConfig, train
from benchmarks.finetune import held_out_folders
from benchmarks.shared import HELDOUT_DEFAULT, HELDOUT_MODELS, faces_dev
from benchmarks.synth import Person, load_people

OUT = Path(__file__).resolve().parent / "out"
HALF_SEED = 99
#: the held-out twins and how each was trained (benchmarks/models/LICENSE)
RECIPES = {
    "faceapi": ("faceapi-ft-heldout", {"epochs": 12, "freeze_backbone": False, "lr": 1e-4, "class_weights": "sqrt"}),
    "minixception": ("minixception-ft-heldout", {"epochs": 40, "freeze_backbone": True, "class_weights": "balanced"}),
}


def halves(work: Path, faces: Path, extra: Path | None) -> tuple[Path, dict[str, Path]]:
    """work/train = the split's training side + half A of the held-out people; B's photos by part."""
    train_dir, test_dir, test_extra = held_out_folders(faces, work, extra)
    parts = {"faces-dev B": test_dir} | ({"faces-extra B": test_extra} if test_extra is not None else {})
    out: dict[str, Path] = {}
    for name, folder in parts.items():
        a, b = split(read_folder(folder).samples, 0.5, seed=HALF_SEED)
        people = Counter(s.group for s in a)
        print(f"{name}: A {len(a)} photos of {len(people)} people (biggest {people.most_common(3)}), B {len(b)}")
        for samples, root in ((a, train_dir), (b, work / name.replace(" ", "-"))):
            for s in samples:
                (root / s.label).mkdir(parents=True, exist_ok=True)
                shutil.move(s.path, root / s.label / s.path.name)
        out[name] = work / name.replace(" ", "-")
    return train_dir, out


def people_of_b(faces: Path) -> list[Person]:
    from benchmarks.accuracy import held_out

    people = held_out(load_people(faces))
    _, b = split([Sample(Path(p.file), p.label) for p in people], 0.5, seed=HALF_SEED)
    names = {s.path.name for s in b}
    return [p for p in people if p.file in names]


def main() -> None:
    from app.cli.faces import evaluate_model_on_faces

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=sorted(RECIPES), default="faceapi")
    parser.add_argument("--epochs", type=int, default=None, help="default: the twin's recipe")
    parser.add_argument("--max-minutes", type=float, default=20.0)
    parser.add_argument("--faces", type=Path, default=faces_dev())
    parser.add_argument("--photos", type=int, default=0, help="score at most this many B photos a part (0: all)")
    parser.add_argument("--videos", type=int, default=8, help="walkthroughs of B's people (0: none)")
    parser.add_argument("--out", type=Path, default=OUT / "everyone")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    # the twins and the new model side by side, registered by name; the new ensemble gets the
    # twin ensemble's reliability fit, so only the weights differ
    models = args.out / "models"
    shutil.copytree(HELDOUT_MODELS, models, dirs_exist_ok=True)
    os.environ["GROUPMOOD_MODELS_DIR"] = str(models)
    extra = args.faces.parent / "faces-extra"
    twin, recipe = RECIPES[args.backbone]
    recipe = recipe | ({"epochs": args.epochs} if args.epochs else {})
    plus = f"{args.backbone}-plus-a"
    shutil.copyfile(
        reliability_path(HELDOUT_DEFAULT, models), reliability_path(HELDOUT_DEFAULT.replace(twin, plus), models)
    )
    report: dict[str, object] = {"backbone": args.backbone, "recipe": recipe}
    with tempfile.TemporaryDirectory() as tmp:
        train_dir, parts = halves(Path(tmp), args.faces, extra if (extra / "labels.csv").is_file() else None)
        t0 = time.monotonic()
        training = TrainConfig(backbone=args.backbone, max_minutes=args.max_minutes, **recipe)  # type: ignore[arg-type]
        trained = train(train_dir, models / f"{plus}.pt", training)
        print(f"trained on the training side + A: {trained.epochs_run} epochs in {time.monotonic() - t0:.0f} s")
        pairs = {"alone": (twin, plus), "ensemble": (HELDOUT_DEFAULT, HELDOUT_DEFAULT.replace(twin, plus))}
        photos: dict[str, dict[str, object]] = {}
        for part, folder in parts.items():
            samples = read_folder(folder).samples
            samples = samples[: args.photos] if args.photos else samples
            for kind, models in pairs.items():
                for label, model in zip(("twin", "plus A"), models, strict=True):
                    s, _ = evaluate_model_on_faces(model, [x.path for x in samples], [x.label for x in samples])
                    photos[f"{part}, {kind}, {label}"] = {"n": len(samples), **s.as_dict()}
                    print(
                        f"  {part} ({len(samples)}) {kind:<8} {label:<7} "
                        f"7-class {s.accuracy:.1%}  valence {s.valence_accuracy:.1%}",
                        flush=True,
                    )
        report["photos"] = photos
    if args.videos:
        from benchmarks.accuracy import Engines, score_walks, walkthroughs

        walks = walkthroughs(people_of_b(args.faces), args.videos, args.out, prefix="walkB")
        engines = Engines()
        runs: dict[str, object] = {}
        for label, model in zip(("twin", "plus A"), pairs["ensemble"], strict=True):
            config = PipelineConfig.for_method("default", model=model)
            r = score_walks(walks, config, engines.detector(config), engines.classifier(config))
            runs[label] = r
            print(
                f"  walkthroughs of B ({args.videos}), {label:<7} per-frame {r['frame_valence_acc']:.1%}  "
                f"scenes {r['scenes_right']}  videos {r['videos_right']}  by height {r['face_valence_acc_by_height']}",
                flush=True,
            )
        report["walkthroughs"] = runs
    (args.out / "everyone.json").write_text(json.dumps(report, indent=2, default=str))
    print(f"wrote {args.out / 'everyone.json'}")


if __name__ == "__main__":
    main()
