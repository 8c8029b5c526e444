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
import warnings

# subcommand → module in tracker.commands; each module has add_parser(subparsers) and run(args)
COMMANDS = ["record", "import", "predict", "evaluate", "fit", "learn", "experiment", "track", "bootstrap", "view", "demo"]
# commands whose module name differs from the command (``import`` is a Python keyword)
MODULES = {"import": "import_"}


# the range of every integer option of this name, whichever command takes it: checked while parsing, so that
# a value no command can use is one line and status 2 before any work (a negative --seed once crashed every
# command in numpy's SeedSequence, after bootstrap had written its plan.json)
INT_RANGES = {"seed": (0, None), "first_index": (0, None), "port": (1, 65535), "trials": (1, None),
              "particles": (1, None), "rounds": (0, None), "holdout": (1, None), "folds": (2, None),
              "jobs": (1, None), "samples": (0, None)}


def _check_int_options(args: argparse.Namespace) -> None:
    """Refuse an integer option outside its range (INT_RANGES), named by its flag."""
    from predictors.errors import BadInput

    for dest in args._ints:
        value = getattr(args, dest, None)
        low, high = INT_RANGES[dest]
        if value is not None and (value < low or (high is not None and value > high)):
            bound = f"{low}-{high}" if high is not None else f"at least {low}"
            raise BadInput(dest, f"must be {bound}, got {value}")


def _all_actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """A parser's actions and those of its subcommands (``import mitpush``)."""
    actions = []
    for action in parser._actions:
        actions.append(action)
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                actions += _all_actions(sub)
    return actions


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
        ints = sorted({a.dest for a in _all_actions(command) if a.type is int and a.dest in INT_RANGES})
        command.set_defaults(_run=module.run, _flags=_option_flags(command), _ints=ints)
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
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings(args.command, warnings.showwarning)
        return _run(args)


def _one_line_warnings(command: str, show):
    """Input warnings (predictors.errors.InputWarning) as one line on stderr, like the errors."""
    from predictors.errors import InputWarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InputWarning):
            print(f"pushtrack {command}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    return showwarning


def _run(args: argparse.Namespace) -> int:
    from predictors.errors import BadInput
    from predictors.sweep import PieceFailed

    try:
        _check_int_options(args)
        return int(args._run(args) or 0)
    except BadInput as exc:
        where = args._flags.get(exc.where, exc.where)
        print(f"pushtrack {args.command}: error: {where}: {exc.problem}", file=sys.stderr)
        return 2
    except PieceFailed as exc:
        print(f"{exc.remote_traceback.rstrip()}\npushtrack {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"pushtrack {args.command}: error: not enough memory for what the options ask (a --samples or"
              " --particles too large?)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pushtrack {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
