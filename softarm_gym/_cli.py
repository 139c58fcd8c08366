"""What every ``softarm-gym`` subcommand shares: its parser, plain-text help, and the boundary that turns a
user's mistake into one line."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from typing import Any, NoReturn

__all__ = ["USER_ERRORS", "command_parser", "plain", "run_command"]

_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")  # :class:`~a.b.C` -> C; :doc:`text <target>` -> text
_LITERAL = re.compile(r"``([^`]+)``")


def plain(doc: str | None) -> str:
    """A docstring as plain text for ``--help``: reStructuredText roles and literals unwrapped."""
    if not doc:
        return ""

    def role(match: re.Match[str]) -> str:
        text = match.group(1)
        return text.rsplit(".", 1)[-1] if match.group(0).startswith(":") and "~" in match.group(0) else text

    return _LITERAL.sub(r"\1", _ROLE.sub(role, doc)).replace("::\n", ":\n")


def command_parser(prog: str | None, doc: str | None, **kwargs: Any) -> argparse.ArgumentParser:
    """The parser of one subcommand: its program name as users type it, its docstring as plain text."""
    return argparse.ArgumentParser(
        prog=prog, description=plain(doc), formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs
    )


def _user_errors() -> tuple[type[BaseException], ...]:
    import gymnasium.error

    return (
        FileNotFoundError,
        FileExistsError,  # a run folder named again (--run-name, bc --out)
        IsADirectoryError,
        NotADirectoryError,
        PermissionError,
        ValueError,
        gymnasium.error.Error,
    )


USER_ERRORS = _user_errors()
"""What a user's mistake raises (an unknown id, a missing or invalid file, a value out of range): the
loaders and checks raise these with a message that names the argument or file."""


def _user_error(name: str, message: str) -> NoReturn:
    print(f"{name}: error: {' '.join(message.split())} (--debug shows the traceback)", file=sys.stderr)
    sys.exit(2)


def run_command(name: str, function: Callable[[], object], debug: bool) -> None:
    """``function()``; a user error ends with one line on stderr naming the command, and exit code 2
    (``debug``: the traceback instead). A missing extra says what to install."""
    from softarm_gym._extras import MissingExtra

    try:
        function()
    except MissingExtra as error:
        if debug:
            raise
        sys.exit(f"{name}: {error}")
    except USER_ERRORS as error:
        if debug:
            raise
        _user_error(name, str(error) or type(error).__name__)
    except SystemExit as error:  # a check's sys.exit("reason"): the same one line
        if debug or not isinstance(error.code, str):
            raise
        _user_error(name, error.code)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)
    return None
