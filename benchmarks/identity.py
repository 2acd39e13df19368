"""How well face descriptors (app/pipeline/identity.py) tell people apart, by face size and expression.

    python -m benchmarks.identity                    # faces-dev, the shipped int8 weights
    python -m benchmarks.identity --manifest DIR/face_recognition_model-weights_manifest.json  # face-api's own

Each faces-dev photo's biggest YuNet face with the photo margin (app.training.faces.FaceCropper,
as benchmarks.heldout crops them); who it shows from its file name (benchmarks.synth.identity).
Every pair of photos is a same-person or a different-person pair; the descriptor distance should
be small for the first and large for the second. Scored on the held-out people of
benchmarks/finetune.py's split (benchmarks.accuracy.held_out): ROC AUC, the equal error rate, and
the false-accept rate (different people called the same) and false-reject rate (one person called
two) at face-api's 0.6 and at the threshold of equal error on the *other* people (the training
side), so the recommended threshold is not tuned on the pairs it is scored on.

Face size: every crop first shrunk to 24, 32, 48 and 64 px tall (area average) and scaled back
up (bilinear), as a far face on the robot's camera is. Expressions: same-person pairs whose two
photos carry the same expression label vs different labels, each against the different-person
pairs. Speed: ms per crop (wall and CPU) at batch 1 and 8 on one torch thread.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.assets import YUNET_MODEL
from app.pipeline.crops import crop_aligned
from app.pipeline.identity import FACEAPI_THRESHOLD, FaceDescriber, distance, load_quantised, load_tfjs
from app.pipeline.types import FaceBox, Image
from app.pipeline.yunet import YuNetSession
from benchmarks.accuracy import held_out
from benchmarks.faces import LFW_NAME
from benchmarks.shared import faces_dev
from benchmarks.synth import identity, load_people

SIZES = (0, 24, 32, 48, 64)  # 0: the crop as it is


def roc(same: np.ndarray, diff: np.ndarray) -> dict[str, float]:
    """ROC AUC (a same pair closer than a different pair; ties half), the equal error rate and its threshold."""
    values, ordered = np.concatenate([same, diff]), np.sort(diff)
    above = len(diff) - np.searchsorted(ordered, same, side="right")
    tied = np.searchsorted(ordered, same, side="right") - np.searchsorted(ordered, same, side="left")
    auc = (above + tied / 2).sum() / (len(same) * len(diff))
    grid = np.unique(values)
    far = np.searchsorted(ordered, grid, side="right") / len(diff)  # different pairs at or below t
    frr = 1 - np.searchsorted(np.sort(same), grid, side="right") / len(same)  # same pairs above t
    i = int(np.abs(far - frr).argmin())
    return {"auc": float(auc), "eer": float((far[i] + frr[i]) / 2), "eer_threshold": float(grid[i])}


def rates(same: np.ndarray, diff: np.ndarray, threshold: float) -> dict[str, float]:
    return {"far": float((diff <= threshold).mean()), "frr": float((same > threshold).mean())}


def shrink(crop: Image, height: int) -> Image:
    """A crop as a face ``height`` px tall would look, scaled back to its size."""
    if height <= 0 or crop.shape[0] <= height:
        return crop
    h, w = crop.shape[:2]
    small = cv2.resize(crop, (max(1, round(w * height / h)), height), interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def pairs(people: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Upper-triangle index pairs (i, j) and whether each shows one person."""
    i, j = np.triu_indices(len(people), 1)
    who = np.asarray(people)
    return np.stack([i, j], 1), who[i] == who[j]


def describe_all(describer: FaceDescriber, crops: list[Image], batch: int = 16) -> np.ndarray:
    return np.concatenate([describer.describe(crops[k : k + batch]) for k in range(0, len(crops), batch)])


def speed(describer: FaceDescriber, crops: list[Image], batch: int, repeats: int) -> dict[str, float]:
    """ms per crop, wall and CPU (this process), describing ``repeats`` batches of ``batch`` crops."""
    chunks = [crops[(k * batch) % len(crops) :][:batch] for k in range(repeats)]
    describer.describe(chunks[0])  # warm up
    cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    for chunk in chunks:
        describer.describe(chunk)
    wall, cpu1 = time.perf_counter() - wall0, resource.getrusage(resource.RUSAGE_SELF)
    n = sum(len(c) for c in chunks)
    cpu = cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime
    return {"wall_ms": 1000 * wall / n, "cpu_ms": 1000 * cpu / n}


def aligned_crop(session: YuNetSession, image: Image, margin: float) -> Image:
    """The biggest YuNet face, rotated about its centre so that its eyes are level; the whole photo
    when YuNet finds none."""
    rows = session.run(image)
    if not len(rows):
        return image
    r = max(rows, key=lambda row: float(row[2] * row[3]))
    box = FaceBox(float(r[0]), float(r[1]), float(r[2]), float(r[3]), float(r[14]))
    return crop_aligned(image, box, ((float(r[4]), float(r[5])), (float(r[6]), float(r[7]))), margin)


def main() -> None:
    from app.pipeline.config import PipelineConfig
    from app.training.faces import FaceCropper

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=faces_dev(), help="labels.csv + images/ (default faces-dev)")
    parser.add_argument("--manifest", type=Path, help="face-api's own weights manifest instead of the shipped int8")
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES), help="face heights to test (0: as is)")
    parser.add_argument("--margin", type=float, default=None, help="crop margin (default: the photo margin, 0.2)")
    parser.add_argument(
        "--aligned", action="store_true", help="rotate each crop so that YuNet's eyes are level (crop_aligned)"
    )
    parser.add_argument(
        "--thresholds", type=float, nargs="*", default=[0.45, 0.5, 0.55], help="more thresholds to report FAR/FRR at"
    )
    parser.add_argument("--repeats", type=int, default=40, help="batches timed for the speed figures")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/out/identity.json"))
    args = parser.parse_args()

    describer = FaceDescriber(load_tfjs(args.manifest) if args.manifest else load_quantised(), threads=1)
    everyone = load_people(args.faces)
    test_files = {p.file for p in held_out(everyone)}
    config = PipelineConfig() if args.margin is None else PipelineConfig(crop_margin=args.margin)
    cropper = FaceCropper(config)
    session = YuNetSession(YUNET_MODEL) if args.aligned else None
    files, crops, who, labels = [], [], [], []
    for p in everyone:
        image = cv2.imread(str(args.faces / "images" / p.file), cv2.IMREAD_COLOR)
        if image is None:
            continue
        files.append(p.file)
        crops.append(aligned_crop(session, image, config.crop_margin) if session else cropper.crop(image))
        who.append(identity(p.file))
        labels.append(p.label)
    test = np.array([f in test_files for f in files])
    is_lfw = np.array([LFW_NAME.search(Path(f).stem) is not None for f in files])  # else a film still
    print(
        f"{len(files)} photos ({cropper.found} with a YuNet face), held out: {test.sum()} photos of "
        f"{len({who[k] for k in np.flatnonzero(test)})} of the {len(set(who))} people"
    )

    report: dict[str, object] = {
        "photos": len(files),
        "held_out_photos": int(test.sum()),
        "margin": config.crop_margin,
        "aligned": args.aligned,
    }
    for size in args.sizes:
        d = describe_all(describer, [shrink(c, size) for c in crops])
        row: dict[str, object] = {}
        for side, mask in (("train", ~test), ("test", test)):
            idx = np.flatnonzero(mask)
            ij, same = pairs([who[k] for k in idx])
            dist = distance(d[idx[ij[:, 0]]], d[idx[ij[:, 1]]])
            lab = np.asarray(labels)[idx]
            same_label = lab[ij[:, 0]] == lab[ij[:, 1]]
            lfw = is_lfw[idx]
            kinds = np.where(
                lfw[ij[:, 0]] & lfw[ij[:, 1]], "lfw", np.where(~lfw[ij[:, 0]] & ~lfw[ij[:, 1]], "film", "mixed")
            )
            row[side] = {"dist": dist, "same": same, "same_label": same_label, "kind": kinds}
        train, held = row["train"], row["test"]
        assert isinstance(train, dict) and isinstance(held, dict)
        fitted = roc(train["dist"][train["same"]], train["dist"][~train["same"]])
        s, df = held["dist"][held["same"]], held["dist"][~held["same"]]
        result = {
            "same_pairs": int(len(s)),
            "different_pairs": int(len(df)),
            **roc(s, df),
            "at_0.6": rates(s, df, FACEAPI_THRESHOLD),
            "threshold_fitted_on_other_people": fitted["eer_threshold"],
            "at_fitted": rates(s, df, fitted["eer_threshold"]),
            "mean_same": float(s.mean()),
            "mean_different": float(df.mean()),
        }
        for name, keep in (("same_expression", True), ("other_expression", False)):
            sub = held["dist"][held["same"] & (held["same_label"] == keep)]
            result[name] = {"pairs": int(len(sub)), "mean": float(sub.mean()), "auc": roc(sub, df)["auc"]}
        for kind in ("lfw", "film"):
            k_same, k_diff = held["same"] & (held["kind"] == kind), ~held["same"] & (held["kind"] == kind)
            result[f"{kind}_pairs"] = {
                "same_pairs": int(k_same.sum()),
                "people": len({who[k] for k in np.flatnonzero(test & (is_lfw == (kind == "lfw")))}),
                **roc(held["dist"][k_same], held["dist"][k_diff]),
                "at_0.6": rates(held["dist"][k_same], held["dist"][k_diff], FACEAPI_THRESHOLD),
                "at_fitted": rates(held["dist"][k_same], held["dist"][k_diff], fitted["eer_threshold"]),
                "at": {str(t): rates(held["dist"][k_same], held["dist"][k_diff], t) for t in args.thresholds},
            }
            for name, keep in (("same_expression", True), ("other_expression", False)):
                sub = held["dist"][k_same & (held["same_label"] == keep)]
                result[f"{kind}_pairs"][name] = {  # type: ignore[index]
                    "pairs": int(len(sub)),
                    "mean": float(sub.mean()),
                    "auc": roc(sub, held["dist"][k_diff])["auc"],
                }
        report[f"height_{size or 'as_is'}"] = result
        e, o = result["same_expression"], result["other_expression"]
        assert isinstance(e, dict) and isinstance(o, dict)
        print(
            f"height {size or 'as is':>5}: AUC {result['auc']:.3f}  EER {result['eer']:.1%} "
            f"(t {result['eer_threshold']:.3f})  at 0.6 FAR {result['at_0.6']['far']:.1%} "  # type: ignore[index]
            f"FRR {result['at_0.6']['frr']:.1%}  at {fitted['eer_threshold']:.3f} "  # type: ignore[index]
            f"FAR {result['at_fitted']['far']:.1%} FRR {result['at_fitted']['frr']:.1%}  "  # type: ignore[index]
            f"mean same {result['mean_same']:.3f} diff {result['mean_different']:.3f}  "
            f"same expr {e['mean']:.3f} (AUC {e['auc']:.3f}, {e['pairs']})  "
            f"other expr {o['mean']:.3f} (AUC {o['auc']:.3f}, {o['pairs']})",
            flush=True,
        )
        for kind in ("lfw", "film"):
            k = result[f"{kind}_pairs"]
            assert isinstance(k, dict)
            print(
                f"    {kind}-style pairs: AUC {k['auc']:.3f}  EER {k['eer']:.1%} (t {k['eer_threshold']:.3f}), "
                f"at 0.6 FAR {k['at_0.6']['far']:.1%} FRR {k['at_0.6']['frr']:.1%}  at {fitted['eer_threshold']:.3f} "
                f"FAR {k['at_fitted']['far']:.1%} FRR {k['at_fitted']['frr']:.1%}; "
                f"{k['same_pairs']} same pairs of {k['people']} people; same expr {k['same_expression']['mean']:.3f} "
                f"(AUC {k['same_expression']['auc']:.3f}, {k['same_expression']['pairs']}) other expr "
                f"{k['other_expression']['mean']:.3f} (AUC {k['other_expression']['auc']:.3f}, "
                f"{k['other_expression']['pairs']})"
            )
            if args.thresholds:
                print(
                    "      FAR / FRR "
                    + "  ".join(f"at {t}: {v['far']:.1%} / {v['frr']:.1%}" for t, v in k["at"].items())
                )
    sample = [crops[k] for k in np.flatnonzero(test)[:64]]
    report["speed"] = {f"batch_{b}": speed(describer, sample, b, args.repeats) for b in (1, 8)}
    for b, v in report["speed"].items():  # type: ignore[attr-defined]
        print(f"{b}: {v['wall_ms']:.1f} ms a crop wall, {v['cpu_ms']:.1f} ms CPU (1 torch thread)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
