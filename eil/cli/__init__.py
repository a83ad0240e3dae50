"""The ``eil`` command: one subcommand per pipeline step.

Errors the user can act on (``EilError``) print as one line on stderr with exit code 2;
Ctrl-C exits with 130 after cleaning up, SIGTERM the same way with 143.
"""

from __future__ import annotations

import os
import sys

import typer
from tqdm import tqdm

from eil import EilError, interrupts

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Extraneousness-Aware Imitation Learning (EIL).",
)


def _unraisable(info) -> None:
    """The swallowed Ctrl-C is handled by ``interrupts.raise_if_interrupted``; say nothing
    of it (other dropped exceptions print as Python prints them)."""
    if not (interrupts.interrupted() and isinstance(info.exc_value, KeyboardInterrupt)):
        sys.__unraisablehook__(info)


def given_options(ctx: typer.Context) -> set[str]:
    """The options of the running command that the user set on the command line (not left
    at their defaults): what ``--resume`` compares, and what an option that does not apply
    is refused for."""
    sources = {name: ctx.get_parameter_source(name) for name in ctx.params}
    return {name for name, src in sources.items() if src is not None and src.name == "COMMANDLINE"}


def refuse_unused(ctx: typer.Context, **unused: str | None) -> None:
    """An option given on the command line where it does not apply is an error, not
    ignored: ``unused`` maps an option's name to why it does not apply now (None: it does)."""
    given = given_options(ctx)
    flags = {p.name: p.opts[0] for p in ctx.command.params if p.opts}
    for name, why in unused.items():
        if why is not None and name in given:
            raise EilError(f"{flags.get(name, name)} does not apply {why}")


class LazyBar:
    """A tqdm bar that appears on its first update, so that input errors, found before any
    work starts, print alone."""

    def __init__(self, **kw):
        self.kw, self.bar = kw, None

    def update(self, n: int = 1, **postfix) -> None:
        interrupts.raise_if_interrupted()  # a Ctrl-C that Python swallowed stops the work here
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


def _exit_interrupted() -> None:
    print("interrupted (no half-written file is left behind)", file=sys.stderr)
    code = interrupts.exit_code()
    if interrupts.interrupted():
        # a real Ctrl-C / SIGTERM, and every cleanup (finally, with) has run by now: skip
        # the interpreter's teardown, which takes about a second with torch loaded, so that
        # the process ends within a second of the signal
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def main() -> None:
    interrupts.install()  # a polite kill (SIGTERM) stops as Ctrl-C does
    sys.unraisablehook = _unraisable
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
        # a swallowed interruption, and the work ended before a progress update saw it
        if interrupts.interrupted() or code == 130:
            _exit_interrupted()
        if isinstance(code, int) and code != 0:
            sys.exit(code)
    except EilError as err:
        if interrupts.interrupted():  # an error the interruption caused (a stopped worker)
            _exit_interrupted()
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort) as err:
        if isinstance(err.__context__, EOFError) and not interrupts.interrupted():
            # click turns an EOFError (a library reading a truncated file) into an Abort
            print("error: an input file ended early (truncated or empty?)", file=sys.stderr)
            sys.exit(2)
        _exit_interrupted()
    except typer.Exit as err:
        sys.exit(err.exit_code)
    except typer.TyperException as err:  # usage errors: bad or missing options
        print(f"error: {err.format_message()}", file=sys.stderr)
        sys.exit(err.exit_code)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(1)
