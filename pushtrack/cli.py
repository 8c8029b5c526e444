"""The ``pushtrack`` command line: subcommands, exit statuses and one-line errors.

Exit status: 0 done; 2 bad input (one line on stderr naming the file and the problem, no traceback, also
when a piece of a sweep met it on a cluster's worker); 1 an internal failure (a piece of a sweep that failed
is named, with the worker's traceback). Bad input that the library reports by a setting's name
(``BadInput("mass", ...)``) is reported by the command's flag for it (``--mass``) when the command has one of
that name.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand → module in tracker.commands; each module has add_parser(subparsers) and run(args)
COMMANDS = ["record", "import", "predict", "evaluate", "fit", "learn", "experiment", "track", "bootstrap", "view", "demo"]
# commands whose module name differs from the command (``import`` is a Python keyword)
MODULES = {"import": "import_"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors are bad input too: exit 2, one line
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pushtrack", description=(
        "Predict how a pushed object moves, as a probability distribution, and track it in video."))
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f"pushtrack.commands.{MODULES.get(name, name)}")
        command = module.add_parser(sub)
        command.set_defaults(_run=module.run, _flags=_option_flags(command))
    return parser


def _option_flags(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each option's dest → its longest spelling (``mass`` → ``--mass``), to report the library's settings;
    a command's own sub-commands (``import mitpush``) included."""
    flags: dict[str, str] = {}
    for action in parser._actions:
        if action.option_strings:
            flags.setdefault(action.dest, max(action.option_strings, key=len))
        elif isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                for dest, flag in _option_flags(child).items():
                    flags.setdefault(dest, flag)
    return flags


def main(argv: list[str] | None = None) -> int:
    from predictors.errors import BadInput
    from predictors.sweep import PieceFailed

    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except BadInput as exc:
        where = args._flags.get(exc.where, exc.where)
        print(f"pushtrack {args.command}: error: {where}: {exc.problem}", file=sys.stderr)
        return 2
    except PieceFailed as exc:
        print(f"{exc.remote_traceback.rstrip()}\npushtrack {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"pushtrack {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
