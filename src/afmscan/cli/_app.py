"""The ``afmscan`` command group and how it reports errors.

Bad input (:class:`~afmscan._shared.errors.InputError`, a file that cannot be read or
written, a bad option value) is one line on stderr and exit status 2; anything else is a
bug: one line "internal error" and exit status 1 (the traceback with ``AFMSCAN_DEBUG=1``).
Ctrl-C and SIGTERM stop the run, keep no partial output, and exit with 130 / 143.
"""

from __future__ import annotations

import json
import os
import signal
import sys

import click

from .. import __version__

__all__ = ["main", "print_json", "fail"]


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that clean-up code runs as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _one_line(exc):
    msg = str(exc).strip()
    if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in msg:
        msg = f"{exc.filename}: {exc.strerror or msg}"
    elif isinstance(exc, OSError) and exc.filename is None and exc.strerror:
        msg = f"cannot write or read: {exc.strerror} (errno {exc.errno})"
    return msg.splitlines()[0] if msg else type(exc).__name__


def fail(message):
    """Exit with one line on stderr and status 2 (bad input)."""
    click.echo(f"afmscan: error: {message}", err=True)
    sys.exit(2)


def _signal_behind(exc):
    """The Ctrl-C / SIGTERM exception that ``exc`` was raised while handling, if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (KeyboardInterrupt, _Terminated)):
            return exc
        seen.add(id(exc))
        exc = exc.__context__
    return None


class _Main(click.Group):
    """Click group that turns expected errors into one-line messages with exit code 2."""

    def _invoke_stopping_cleanly(self, ctx):
        """``invoke``; an error raised by clean-up after Ctrl-C or SIGTERM (a module half imported when
        the signal came, a cluster already gone) is the stop it followed, not a bug."""
        try:
            return super().invoke(ctx)
        except Exception as exc:
            behind = _signal_behind(exc)
            if behind is None:
                raise
            raise behind from None

    def invoke(self, ctx):
        from .._shared import budget
        from .._shared.errors import InputError

        saved_env = {k: os.environ.get(k) for k in (budget.MEMORY_ENV, budget.TIME_ENV)}
        old = (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT))
        try:
            signal.signal(signal.SIGTERM, _on_sigterm)
            # Ctrl-C is KeyboardInterrupt even where the parent left SIGINT ignored (a background job)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        except ValueError:                  # not the main thread (e.g. a test runner's)
            old = None
        try:
            return self._invoke_stopping_cleanly(ctx)
        except (InputError, OSError) as exc:
            fail(_one_line(exc))
        except KeyboardInterrupt:
            click.echo("afmscan: interrupted; no partial outputs were kept", err=True)
            sys.exit(130)
        except _Terminated:
            click.echo("afmscan: terminated; no partial outputs were kept", err=True)
            sys.exit(143)
        except click.UsageError as exc:    # bad option values: one line, not the usage text
            hint = f" (see 'afmscan {ctx.invoked_subcommand or ''} --help')".replace("  ", " ")
            fail(f"{exc.format_message()}{hint}")
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception as exc:  # a bug, not bad input: still one line, unless debugging
            if os.environ.get("AFMSCAN_DEBUG"):
                raise
            click.echo(f"afmscan: internal error: {type(exc).__name__}: {_one_line(exc)} "
                       f"(set AFMSCAN_DEBUG=1 for the traceback)", err=True)
            sys.exit(1)
        finally:
            if old is not None:
                signal.signal(signal.SIGTERM, old[0])
                signal.signal(signal.SIGINT, old[1])
            for k, v in saved_env.items():        # --max-memory/--max-time hold for this run only
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def print_json(obj):
    """Print ``obj`` as JSON (numpy values converted, no NaN)."""
    from .._shared.jsonutil import json_default

    click.echo(json.dumps(obj, indent=2, default=json_default, allow_nan=False))


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="afmscan")
@click.option("--max-memory", default=None, metavar="SIZE",
              help="Memory budget of one request (e.g. 8GiB; default 4GiB or AFMSCAN_MAX_MEMORY): larger "
                   "requests are refused before they start.")
@click.option("--max-time", default=None, metavar="DURATION",
              help="Time budget of one request (e.g. 2h; default 1h or AFMSCAN_MAX_TIME).")
def main(max_memory, max_time):
    """afmscan: how fast can this stage image this sample, and how good is the image?

    Simulates sub-sampled AFM imaging on an MPC-controlled piezo stage (Braker & Pao)
    and reconstructs the image by compressed sensing.
    """
    from .._shared import budget

    if max_memory is not None:
        os.environ[budget.MEMORY_ENV] = str(budget.parse_bytes(max_memory, "--max-memory"))
    if max_time is not None:
        os.environ[budget.TIME_ENV] = str(budget.parse_seconds(max_time, "--max-time"))


@main.group("bench")
def bench():
    """Benchmarks that print figures (ratios against peers measured in the same run)."""
