"""The ``groupmood`` command: a module per command, each with ``register(sub)`` and a ``run``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from app.cli import adapt, analyze, dataset, evaluate, faces, inspect, models, report, serve, stream, token, train
from app.cli.common import EXIT_USAGE
from app.cli.faces import evaluate_model_on_faces

__all__ = ["build_parser", "evaluate_model_on_faces", "main"]

DESCRIPTION = """\
groupmood tells how the groups a social robot met felt, and when.

It detects the faces in every frame of a recording, classifies each face's emotion,
fuses the faces of a frame into the group's valence (positive, neutral, negative), and
splits the recording into scenes - the groups the robot walked up to - from the size
of the biggest face in each block of --beta frames (Quiroz et al., 2022).
"""

#: in the order ``groupmood --help`` lists them
COMMANDS = (analyze, inspect, evaluate, report, serve, token, stream, dataset, train, adapt, models, faces)


def installed_version() -> str:
    """The installed distribution's version (its metadata); in a bare source checkout, ``app.__version__``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("groupmood")
    except PackageNotFoundError:
        from app import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="groupmood", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"groupmood {installed_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(sub)
    _remember_parsers(parser)
    return parser


def _remember_parsers(parser: argparse.ArgumentParser) -> None:
    """Each (sub)command's parser in its own namespace (the deepest one wins), so that a wrong
    option is reported with the usage of the command it was given to, not the top-level usage."""
    parser.set_defaults(command_parser=parser)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in set(action.choices.values()):
                _remember_parsers(child)


#: the arguments that name a file or folder to read: checked before any heavy import
INPUTS = ("input", "labels", "bag")


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    args, extra = build_parser().parse_known_args(argv)
    if extra:
        args.command_parser.error(f"unrecognized arguments: {' '.join(extra)}")
    for name in INPUTS:
        path = getattr(args, name, None)
        if isinstance(path, Path) and not path.exists():
            parser = args.command_parser  # one line, as the engine's own input errors
            parser.exit(EXIT_USAGE, f"{parser.prog}: error: {path}: no such file or folder\n")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(argv)  # usage errors and missing inputs first, before the engine's imports
    from app.pipeline.evaluate import LabelsError
    from app.pipeline.models import ModelError
    from app.pipeline.sources import SourceError
    from app.training.data import DatasetError

    try:
        code: int = args.run(args)
        return code
    except (SourceError, LabelsError, ModelError, DatasetError) as exc:
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # invalid settings, e.g. --beta 0
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("groupmood: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `groupmood analyze ... | head`: the reader left, not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
