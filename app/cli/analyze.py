"""``groupmood analyze``: one recording, its summary, and the files it can write."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli.common import add_engine_options, add_images_option, engine_config, run_analysis
from app.cli.summary import print_summary

ANALYZE_EPILOG = """\
methods:
  default  YuNet faces (small ones looked for again on the frame scaled up 2x), Kalman face
           tracks, each face read by two networks fine-tuned on faces-dev + faces-extra
           (face-api.js's and the FER2013 mini-Xception), each reading weighted by its
           reliability and smoothed both ways along its track (2 s time constant, never
           across a change of valence: --smooth, --change-penalty), faces weighted by
           reliability in fusion, a scene cut where the median biggest face of a block of
           frames shrinks by 25%
  paper    Viola-Jones faces, FER2013 mini-Xception, no tracking or smoothing, predominant
           fusion, scenes cut on any face-size drop (Quiroz et al. 2022, Algorithm 1)

scene and video emotion (--scene-rule):
  frames    the predominant valence of the frames with a face, each frame once (the paper's
            rule; default): a scene of 50 happy and 40 sad frames is positive, and mixed
  weighted  each frame weighs its confidence, a polar frame 1.5x a neutral one (the default
            before; it leans to the most confidently read class, happy)
  every scene and the video also show their shares (% positive / neutral / negative of the
  frames with a face); "mixed" when the top share is under 50% or within 10 points of the next

fusion (how the faces of one frame become the group's emotion):
  predominant  the most frequent face valence; positive/negative weigh 1.5x neutral
  area         face valences weighted by face area (near people count more)
  mean         mean of the faces' probability vectors, then the strongest valence

examples:
  groupmood analyze visit.mp4
  groupmood analyze visit.mp4 --json visit.json --keyframes visit-keyframes/
  groupmood analyze frames/ --method paper --beta 15 --csv frames.csv
  groupmood analyze visit.mp4 --annotate visit-blurred.mp4 --blur-faces
  groupmood analyze run.bag --topic /pepper/camera/front/image_raw
  groupmood analyze holiday-photos/ --images photos --json photos.json
  groupmood analyze visit.mp4 --faces-csv faces.csv --site "Hall 2" --robot pepper

image folders (--images): a folder of a video's frames is analysed as a video (tracks,
smoothing, scenes); a folder of unrelated photos photo by photo. auto takes a folder as frames
only when all names are one prefix plus consecutive numbers and all images have one size.
"""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    a = sub.add_parser(
        "analyze",
        aliases=["analyse"],
        help="analyse a video, an image folder, an image or a ROS bag",
        description="Analyse a recording: faces, emotions, scenes.",
        epilog=ANALYZE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    a.add_argument(
        "input",
        type=Path,
        help="video file (mp4, avi, mkv, mov...), folder of images, an image, or a ROS bag "
        "(.bag, .db3, .mcap, ROS 2 bag folder)",
    )
    a.add_argument(
        "--topic",
        default=None,
        help="ROS bags: the image topic to read (needed when the bag has several; `groupmood inspect` lists them)",
    )
    add_engine_options(a)
    add_images_option(a)
    a.add_argument(
        "--scene-rule",
        choices=["frames", "weighted"],
        default=None,
        help="how a scene's and the video's emotion is read from its frames (default frames: each frame "
        "with a face counts once; weighted: by confidence, polar frames 1.5x)",
    )
    a.add_argument("--json", type=Path, metavar="OUT.json", help="write the full analysis (groupmood.analysis/2)")
    a.add_argument("--csv", type=Path, metavar="OUT.csv", help="write one row per frame")
    a.add_argument(
        "--faces-csv",
        type=Path,
        metavar="OUT.csv",
        help="write one row per face per frame (frame, time, person, box, label, the 7 probabilities, "
        "reliability); a folder: the file is named after the site, robot, recording, method and model",
    )
    a.add_argument("--site", default=None, help="with --faces-csv: the site, written in each row and the file name")
    a.add_argument("--robot", default=None, help="with --faces-csv: the robot, written in each row and the file name")
    a.add_argument("--keyframes", type=Path, metavar="DIR", help="write an annotated key frame per scene")
    a.add_argument("--annotate", type=Path, metavar="OUT.mp4", help="write the video with boxes and emotions")
    a.add_argument(
        "--blur-faces",
        action="store_true",
        help="blur every detected face in --keyframes and --annotate (visitors stay unrecognisable)",
    )
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from app.pipeline.export import faces_csv_name, recording_fields, write_csv, write_faces_csv, write_json
    from app.pipeline.render import render
    from app.pipeline.sources import open_source

    if args.blur_faces and not (args.keyframes or args.annotate):
        print("groupmood: --blur-faces changes only --keyframes and --annotate; neither was given", file=sys.stderr)
    config = engine_config(args)
    if args.scene_rule:
        config = replace(config, scene_rule=args.scene_rule)
    analysis = run_analysis(args.input, config, quiet=args.quiet, topic=args.topic, images=args.images)
    print_summary(analysis)
    if args.json:
        write_json(analysis, args.json)
        print(f"wrote {args.json}")
    if args.csv:
        write_csv(analysis, args.csv)
        print(f"wrote {args.csv}")
    if args.faces_csv:
        fields = recording_fields(
            title=args.input.name, method=config.method, model=config.model, site=args.site, robot=args.robot
        )
        out = args.faces_csv / faces_csv_name(fields) if args.faces_csv.is_dir() else args.faces_csv
        write_faces_csv(analysis, out, fields)
        print(f"wrote {out}")
    if args.keyframes or args.annotate:
        written = render(
            open_source(args.input, topic=args.topic, images=args.images),
            analysis,
            keyframes_dir=args.keyframes,
            video_path=args.annotate,
            blur=args.blur_faces,
        )
        if args.keyframes:
            print(f"wrote {sum(1 for p in written if p.suffix == '.jpg')} key frames to {args.keyframes}")
        if args.annotate:
            print(f"wrote {args.annotate}")
    return 0
