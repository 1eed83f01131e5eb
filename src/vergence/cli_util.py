"""What every ``vergence`` command does with an error it expects: one line, exit code 2.

A :class:`~vergence.errors.VergenceError` (or a file-system ``OSError``: a folder that cannot
be made, a disk that is full) is printed as ``error: <message>`` with rich markup off, so a
message holding ``[record]`` or a path with brackets prints as written, and unwrapped, so a
long path stays one piece; the command then exits with code 2. Anything else is a bug and
keeps its traceback.
"""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.text import Text


def fail(console: Console, exc: BaseException) -> NoReturn:
    """Print ``error: <exc>`` (red ``error:``, the message verbatim) and exit with code 2."""
    msg = str(exc)
    if isinstance(exc, OSError) and not msg.strip():
        msg = type(exc).__name__
    console.print(Text.assemble(("error:", "red"), " ", msg), soft_wrap=True, highlight=False)
    raise typer.Exit(2) from None
