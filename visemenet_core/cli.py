"""`visemenet` command line (also `python -m visemenet_core`).

Subcommands: features, infer, align, eval, corpus, train, score, average, widen, export. Each module
that owns a subcommand provides `add_parser(subparsers)`.

Errors: every failure a user can cause (bad audio, model, Animation JSON, option or output; any
OSError such as a full disk or a missing permission) prints one line, `visemenet CMD: error: ...`
naming the file, and exits 2; Ctrl-C exits 130. Anything else is a bug: one line,
`visemenet CMD: error: TYPE: MESSAGE (rerun with --debug for the traceback)`, and exit 1 (as the
add-on's batch CLI, blender_addon/cli.py). `--debug` shows the full traceback of either kind.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import List, Optional

# (subcommand module, attribute) pairs; each add_parser(sub) registers its subcommand(s).
_SUBCOMMAND_MODULES = (
    "visemenet_core.commands",        # features, infer, align, eval
    "visemenet_core.training.corpus.cli",   # corpus build, corpus label-real
    "visemenet_core.training.cli",          # train, score
    "visemenet_core.training.average",      # average
    "visemenet_core.training.widen",        # widen
    "visemenet_core.exporters",       # export (rhubarb, moho)
)


class CliError(Exception):
    """A user-facing failure: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="visemenet",
        description="Audio-driven JALI lip sync (VisemeNet): audio in, viseme rig curves out.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _SUBCOMMAND_MODULES:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as ex:
            if ex.name and mod.startswith(ex.name):
                continue      # optional part not installed / not present
            raise
        m.add_parser(sub)
    return p


def _one_line(ex: BaseException) -> str:
    """The message of a user error; an OSError from the standard library ("[Errno 2] No such
    file or directory: 'x'") reads "x: No such file or directory"."""
    if isinstance(ex, OSError) and ex.filename and ex.strerror:
        return f"{ex.filename}: {ex.strerror}"
    text = str(ex)
    return text.splitlines()[0] if text else type(ex).__name__


def main(argv: Optional[List[str]] = None) -> int:
    from .audio import AudioError
    from .model_io import ModelError
    from .result import AnimationFormatError
    parser = build_parser()
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error (for bug reports)")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    # the project's own error types, ValueError (bad values, checked options) and OSError
    # (safe_io.OutputError, missing files, permissions, a full disk)
    known = (AudioError, ModelError, AnimationFormatError, CliError, ValueError, OSError)
    try:
        rc = args.func(args)
    except known as ex:
        if args.debug:
            raise
        print(f"visemenet {args.command}: error: {_one_line(ex)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"visemenet {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as ex:            # a bug: one line, the traceback only with --debug
        if args.debug:
            raise
        print(f"visemenet {args.command}: error: {type(ex).__name__}: {_one_line(ex)} "
              "(rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
