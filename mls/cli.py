"""mls: acquisition and direct georeferencing for a backpack mobile laser scanner.

A typical session: `mls simulate -o walk` (or record the backpack with `mls launch`), then
`mls process walk -o products` (trajectory, LAS cloud with per-point sigma, report), `mls view
products`, and `mls evaluate products/cloud.las --reference REF -o evaluation`. `mls demo` runs all
of it on the default simulated walk. User errors print as one line with exit code 2; set
MLS_DEBUG=1 to see tracebacks.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from mls.errors import MlsError

#: (subcommand, module). Only subcommands that work are listed.
COMMANDS: list[tuple[str, str]] = [
    ("demo", "mls.demo"),
    ("simulate", "mls_sim.command"),
    ("process", "mls.process"),
    ("georef", "mls_georef.command"),
    ("evaluate", "mls_georef.evaluate.command"),
    ("calibrate", "mls_georef.calibrate.command"),
    ("emulate", "mls.emulate"),
    ("launch", "mls.launch"),
    ("record", "mls.record"),
    ("replay", "mls.replay"),
    ("bag", "mls.bag_command"),
    ("status", "mls.status"),
    ("view", "mls.view"),
]


def _doc_parts(module) -> tuple[str, str]:
    doc = (module.__doc__ or "").strip()
    first, _, rest = doc.partition("\n")
    return first.strip(), rest.strip()


def build_parser() -> argparse.ArgumentParser:
    top_help, top_desc = _doc_parts(sys.modules[__name__])
    parser = argparse.ArgumentParser(
        prog="mls", description=top_help + "\n\n" + top_desc,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'mls <command> --help' for the inputs, outputs and units of each command.")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for name, modname in COMMANDS:
        module = importlib.import_module(modname)  # a broken command module is a bug: let it raise
        short, desc = _doc_parts(module)
        p = sub.add_parser(name, help=short, description=(short + "\n\n" + desc).strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    debug = os.environ.get("MLS_DEBUG") not in (None, "", "0")
    try:
        return int(args._run(args) or 0)
    except MlsError as exc:
        if debug:
            raise
        print(f"mls {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mls {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # a bug, not a user error: still one line unless debugging
        if debug:
            raise
        print(f"mls {args.command}: internal error: {type(exc).__name__}: {exc} "
              "(run with MLS_DEBUG=1 for the traceback, and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
