"""The ``eil`` command: one subcommand per pipeline step.

Errors the user can act on (``EilError``) print as one line on stderr with exit code 2;
Ctrl-C exits with 130 after cleaning up, SIGTERM the same way with 143.
"""

from __future__ import annotations

import os
import signal
import sys

import typer
from tqdm import tqdm

from eil import EilError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Extraneousness-Aware Imitation Learning (EIL).",
)


_interrupted = False
_stop_signal = signal.SIGINT  # the signal that interrupted us: exit code 128 + its number


def _on_sigint(signum, frame) -> None:
    """Ctrl-C or SIGTERM: remember it, then raise as Python does on Ctrl-C, so SIGTERM gets
    the same cleanup (exit 143 instead of 130). Python drops an exception raised inside a
    weakref callback or a ``__del__`` (it prints "Exception ignored"), so a signal that lands
    there would be lost; the flag lets the next progress update raise it again."""
    global _interrupted, _stop_signal
    _interrupted = True
    _stop_signal = signal.Signals(signum)
    raise KeyboardInterrupt


def interrupted_exit_code() -> int:
    """130 after Ctrl-C, 143 after SIGTERM (the shell's 128 + signal number)."""
    return 128 + int(_stop_signal)


def _unraisable(info) -> None:
    """The swallowed Ctrl-C is handled by the flag; say nothing of it (other dropped
    exceptions print as Python prints them)."""
    if not (_interrupted and isinstance(info.exc_value, KeyboardInterrupt)):
        sys.__unraisablehook__(info)


def raise_if_interrupted() -> None:
    if _interrupted:
        raise KeyboardInterrupt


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


def _exit_interrupted() -> None:
    print("interrupted (no half-written file is left behind)", file=sys.stderr)
    code = interrupted_exit_code()
    if _interrupted:
        # a real Ctrl-C / SIGTERM, and every cleanup (finally, with) has run by now: skip
        # the interpreter's teardown, which takes about a second with torch loaded, so that
        # the process ends within a second of the signal
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def main() -> None:
    global _interrupted, _stop_signal
    _interrupted, _stop_signal = False, signal.SIGINT  # only a signal to this run counts
    signal.signal(signal.SIGINT, _on_sigint)
    signal.signal(signal.SIGTERM, _on_sigint)  # a polite kill stops as Ctrl-C does
    sys.unraisablehook = _unraisable
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
        if _interrupted or code == 130:  # swallowed, and the work ended before a progress
            _exit_interrupted()  # update saw it
        if isinstance(code, int) and code != 0:
            sys.exit(code)
    except EilError as err:
        if _interrupted:  # an error that the interruption itself caused (a stopped worker)
            _exit_interrupted()
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort) as err:
        if isinstance(err.__context__, EOFError) and not _interrupted:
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
