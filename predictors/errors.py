"""The one error type that means "the user gave us something we cannot use"."""

from __future__ import annotations

import os


class BadInput(Exception):
    """Bad input from the user: the command line reports it in one line and exits with status 2.

    Library code names the file or the setting (a parameter's name, e.g. ``mass``), never a command-line
    flag: the command line reports a setting by its flag when it has one.

    Args:
        where: the file (or setting) that is wrong.
        problem: what is wrong with it, in a few words.
    """

    def __init__(self, where: str | os.PathLike, problem: str) -> None:
        self.where = os.fspath(where)
        self.problem = problem
        super().__init__(f"{self.where}: {problem}")

    def __reduce__(self):
        # so that it crosses a process pool (bootstrap --jobs, the benchmarks) as itself
        return (type(self), (self.where, self.problem))


class InputWarning(UserWarning):
    """Input that is probably wrong but may be meant (an object that starts below the table): the command line
    prints it in one line on stderr and goes on."""
