"""The ``eil`` command: one subcommand per pipeline step.

Errors the user can act on (``EilError``) print as one line on stderr with exit code 2;
Ctrl-C exits with 130 after cleaning up.
"""

from __future__ import annotations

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


class LazyBar:
    """A tqdm bar that appears on its first update, so that input errors, found before any
    work starts, print alone."""

    def __init__(self, **kw):
        self.kw, self.bar = kw, None

    def update(self, n: int = 1, **postfix) -> None:
        from tqdm import tqdm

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
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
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
