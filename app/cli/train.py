"""``groupmood train``: train or fine-tune the emotion classifier on a labelled folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    t = sub.add_parser(
        "train",
        help="train or fine-tune the emotion classifier on a labelled folder",
        description="Train on DIR/<label>/*.jpg (split by person), early stopping on validation loss; "
        "writes MODEL.pt and a MODEL.report/ folder (curves, confusion, metrics).",
    )
    t.add_argument("dir", type=Path)
    t.add_argument("--backbone", choices=["minixception", "vggface", "faceapi"], default="minixception")
    t.add_argument(
        "--freeze-backbone",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="train only the classification head (default) or the whole network",
    )
    t.add_argument("--weights", help="vggface: the VGG-Face port's PyTorch state dict (vgg_face_dag.pth)")
    t.add_argument("--epochs", type=int, default=20)
    t.add_argument("--val-split", type=float, default=0.18)
    t.add_argument("--out", type=Path, required=True, metavar="MODEL.pt")
    t.add_argument(
        "--register",
        metavar="NAME",
        help="also register the model under NAME in the data folder's models/ (use --model NAME; the "
        "dashboard, API and live streams of `serve --data` that folder offer it by that name)",
    )
    t.add_argument("--data", type=Path, default=None, help="data folder to register in (default ./groupmood-data)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import shutil

    from app.pipeline.model_store import write_trained_sidecar
    from app.pipeline.models import BUNDLED, REGISTERED_NAME
    from app.settings import Settings
    from app.training.train import TrainConfig, train

    if args.register and (not REGISTERED_NAME.fullmatch(args.register) or args.register in BUNDLED):
        print(
            f"groupmood train: --register {args.register!r}: a name of letters, digits, - _ . (not a path, "
            f"not one of {', '.join(BUNDLED)})",
            file=sys.stderr,
        )
        return 2

    config = TrainConfig(
        backbone=args.backbone,
        freeze_backbone=args.freeze_backbone,
        epochs=args.epochs,
        val_split=args.val_split,
        weights=args.weights,
        name=args.register,
    )
    r = train(args.dir, args.out, config, quiet=args.quiet)
    print(
        f"trained {r.epochs_run} epochs in {r.seconds:.0f} s (best: epoch {r.best_epoch}); validation "
        f"accuracy {r.val_accuracy:.1%}, valence {r.val_valence_accuracy:.1%}; labels {', '.join(r.labels)}"
    )
    print(f"wrote {r.model} and {r.report_dir}/")
    if args.register:
        target = Settings(**({"data_dir": args.data} if args.data else {})).registry / f"{args.register}.pt"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(r.model, target)
        write_trained_sidecar(
            target.parent,
            args.register,
            parent=args.backbone,
            meta={
                "score": {"val_accuracy": round(r.val_accuracy, 4), "val_valence": round(r.val_valence_accuracy, 4)},
                "classes": list(r.labels),
            },
        )
        print(f"registered as {args.register!r} ({target}); use --model {args.register}")
    return 0
