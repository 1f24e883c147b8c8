"""`visemenet` command line (also `python -m visemenet_core`).

Subcommands: features, infer, align, eval, corpus, train, export. Each module that owns a subcommand
provides `add_parser(subparsers)`; errors of the project's own types print one line and exit 2.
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


def main(argv: Optional[List[str]] = None) -> int:
    from .audio import AudioError
    from .model_io import ModelError
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    known = [AudioError, ModelError, CliError, ValueError, FileNotFoundError]
    try:
        rc = args.func(args)
    except tuple(known) as ex:
        print(f"visemenet {args.command}: error: {ex}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
