"""The one error type users see, and the one way a command ends on it: its message, one line
naming the problem and the fix, as ``error: <message>`` on stderr and exit code 2, whichever
command met it (``sketchsweep ...`` or ``python -m analysis``, which may not import
sketchsweep: so this lives here, below both)."""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Callable, Sequence


class UserError(ValueError):
    """Bad input (a config value, a grid file, a dataset folder). The CLI prints it and exits 2."""


class DataError(UserError):
    """A dataset folder, manifest or image that cannot be used; the message names the fix."""


def one_line(e: BaseException) -> str:
    """``e``'s message on one line (its whitespace runs, newlines too, as single spaces)."""
    return " ".join(str(e).split())


def closest(name: str, known: Sequence[str]) -> str | None:
    """The one of ``known`` that ``name`` looks like a typo of (difflib), or None."""
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.7)
    return close[0] if close else None


def unknown_names(kind: str, names: Sequence[str], known: Sequence[str]) -> str:
    """The one-line refusal of the unknown ``names`` of a ``kind`` ("config field", "key"):
    a did-you-mean for each close to one of ``known`` (``closest``), then every valid one."""
    hints = []
    for n in names:
        close = closest(n, known)
        hints.append(f"{n!r} (did you mean {close!r}?)" if close else repr(n))
    plural = "s" if len(names) > 1 else ""
    noun = kind.split()[-1]
    return f"unknown {kind}{plural} {', '.join(hints)}: valid {noun}s are {', '.join(known)}"


class CommandParser(argparse.ArgumentParser):
    """An argparse parser whose errors (a missing option, a value of the wrong type) are
    UserErrors, so they end as every other error does: one line, naming ``--help``. Its
    subcommands' parsers are of this class too (argparse makes them of the parent's)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UserError(f"{self.prog}: {message}: see {self.prog} --help")


def exit_code(command: Callable[[], int | None]) -> int:
    """Run ``command`` and return its exit code: a UserError prints ``error: <one line>`` on
    stderr and gives 2, Ctrl-C prints ``interrupted`` and gives 130."""
    try:
        return int(command() or 0)
    except UserError as e:
        print(f"error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
