"""The ``eil`` command: one subcommand per pipeline step.

Errors the user can act on (``EilError``) print as one line on stderr with exit code 2;
Ctrl-C exits with 130 after cleaning up.
"""

from __future__ import annotations

import signal
import sys

import typer

from eil import EilError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Extraneousness-Aware Imitation Learning (EIL).",
)


_interrupted = False


def _on_sigint(signum, frame) -> None:
    """Ctrl-C: remember it, then raise as Python does. Python drops an exception raised
    inside a weakref callback or a ``__del__`` (it prints "Exception ignored"), so a Ctrl-C
    that lands there would be lost; the flag lets the next progress update raise it again."""
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt


def _unraisable(info) -> None:
    """The swallowed Ctrl-C is handled by the flag; say nothing of it (other dropped
    exceptions print as Python prints them)."""
    if not (_interrupted and isinstance(info.exc_value, KeyboardInterrupt)):
        sys.__unraisablehook__(info)


def raise_if_interrupted() -> None:
    if _interrupted:
        raise KeyboardInterrupt


class LazyBar:
    """A tqdm bar that appears on its first update, so that input errors, found before any
    work starts, print alone."""

    def __init__(self, **kw):
        self.kw, self.bar = kw, None

    def update(self, n: int = 1, **postfix) -> None:
        from tqdm import tqdm

        raise_if_interrupted()  # a Ctrl-C that Python swallowed stops the work here
        if self.bar is None:
            self.bar = tqdm(file=sys.stderr, **self.kw)
        if postfix:
            self.bar.set_postfix(refresh=False, **postfix)
        self.bar.update(n)

    def update_to(self, n: int, **postfix) -> None:
        """Move to position ``n`` (a resumed run starts past 0)."""
        self.update(n - (self.bar.n if self.bar is not None else 0), **postfix)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()


# each module registers its commands on ``app``, in this order in ``eil --help``
# isort: off
from eil.cli import data, embed, align, policy, deploy, pipeline  # noqa: E402, F401
# isort: on


def main() -> None:
    signal.signal(signal.SIGINT, _on_sigint)
    sys.unraisablehook = _unraisable
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
        if _interrupted:  # swallowed, and the work ended before a progress update saw it
            code = 130
        if isinstance(code, int) and code != 0:
            if code == 130:
                print("interrupted (no half-written file is left behind)", file=sys.stderr)
            sys.exit(code)
    except EilError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort):
        print("interrupted (no half-written file is left behind)", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as err:
        sys.exit(err.exit_code)
    except typer.TyperException as err:  # usage errors: bad or missing options
        print(f"error: {err.format_message()}", file=sys.stderr)
        sys.exit(err.exit_code)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(1)
