"""What every qsim command shares: JSON output, the ``Error: …`` line, the ``--format`` option.

**JSON.** :func:`to_json` always writes valid JSON (RFC 8259 has no NaN or infinity): a float that
is NaN or ±inf becomes ``null``, as a missing figure does elsewhere in the output; numpy values
become the Python numbers or lists they hold. Everything else is written as :func:`json.dumps`
writes it, indented by 2.

**Errors.** A library error (:class:`~qsim.core.errors.QsimError`) is one ``Error: …`` line on
stderr and exit code :data:`EXIT_ERROR`, never a traceback; Ctrl-C (SIGINT) is ``Error: interrupted``
and :data:`EXIT_INTERRUPTED` (130), SIGTERM the same line and :data:`EXIT_TERMINATED` (143), once
:func:`handle_sigterm` is installed (the ``qsim`` program does). The line is one line: control
characters in a message (a name read from a file) are written escaped. numpy's RuntimeWarnings
(overflow, invalid value) never reach stderr: a number they concern is checked where it is
reported. Anything else that escapes a command (a bug, not an input the user can fix) is still one
``Error: internal error: …`` line with exit code 1, never a traceback (``QSIM_DEBUG=1`` re-raises it).

This module is imported for every command, ``qsim run`` included: it loads nothing heavy.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import signal
import sys
import warnings
from typing import Any, NoReturn

import click

from qsim.core.errors import QsimError

EXIT_ERROR = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM


class Terminated(BaseException):
    """SIGTERM, raised in the main thread by :func:`handle_sigterm`'s handler (a BaseException, like
    KeyboardInterrupt, so that no ``except Exception`` on the way swallows it)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated


def handle_sigterm() -> None:
    """SIGTERM raises :class:`Terminated` in the main thread (the program's setting, not the library's)."""
    signal.signal(signal.SIGTERM, _on_sigterm)


def one_line(text: str) -> str:
    """``text`` with newlines and other control characters escaped, so that it stays one line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)

format_option = click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table",
                             show_default=True, help="Output format.")


def jsonable(obj: Any) -> Any:
    """``obj`` with NaN/±inf floats as None and numpy values as Python ones, dicts and lists walked."""
    if isinstance(obj, float):  # numpy's float64 too (a float subclass)
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if obj is None or isinstance(obj, (str, int)):
        return obj
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return jsonable(obj.tolist())
    return obj  # json.dumps names what it cannot write


def to_json(obj: Any) -> str:
    """The JSON text a ``--format json`` command prints (see the module docstring for NaN/inf)."""
    return json.dumps(jsonable(obj), indent=2, allow_nan=False)


def error_exit(message: str, code: int = EXIT_ERROR) -> NoReturn:
    """Print ``Error: message`` on stderr and exit with ``code``."""
    click.echo(f"Error: {one_line(message)}", err=True)
    sys.exit(code)


@contextlib.contextmanager
def error_lines(interrupted: str = "interrupted"):
    """Library errors, Ctrl-C and SIGTERM inside the block become one ``Error:`` line and the exit
    code; numpy's RuntimeWarnings are silenced; an unexpected exception is ``Error: internal error``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            yield
        except QsimError as exc:
            error_exit(exc.message)
        except KeyboardInterrupt:
            error_exit(interrupted, EXIT_INTERRUPTED)
        except Terminated:
            error_exit(interrupted, EXIT_TERMINATED)
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except RecursionError:
            error_exit("input nested too deeply (simplify the input)")
        except MemoryError:
            error_exit("out of memory (give a smaller input)")
        except Exception as exc:
            if os.environ.get("QSIM_DEBUG"):
                raise
            error_exit(f"internal error: {type(exc).__name__}: {exc} (a bug in qsim, not in your input: "
                       "please report it with the command; QSIM_DEBUG=1 shows the traceback)")


def reports_errors(interrupted: str = "interrupted"):
    """Decorator: the command runs inside :func:`error_lines`, so it behaves the same on its own
    as attached to the ``qsim`` group."""

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            with error_lines(interrupted):
                return fn(*args, **kwargs)

        return wrapper

    return deco


@contextlib.contextmanager
def progress_bar(total: int):
    """A transient rich progress bar on stderr for work of ``total`` steps that can take seconds; yields
    ``step(description)``, called before each step. Shown only on a terminal (CI logs and pipes get
    nothing; ``TTY_COMPATIBLE=1 TTY_INTERACTIVE=1`` force it)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    if not console.is_interactive:
        yield lambda description: None
        return
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=True) as bar:
        task = bar.add_task("", total=total)
        started = [False]

        def step(description: str) -> None:
            if started[0]:
                bar.advance(task)
            started[0] = True
            bar.update(task, description=description)

        yield step
        if started[0]:
            bar.advance(task)  # the last step done
