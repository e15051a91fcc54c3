"""The ``afmscan`` command group and how it reports errors.

Bad input (:class:`~afmscan._shared.errors.InputError`, a file that cannot be read or
written, a bad option value) is one line on stderr and exit status 2; anything else is a
bug: one line "internal error" and exit status 1 (the traceback with ``AFMSCAN_DEBUG=1``).
Ctrl-C and SIGTERM stop the run, keep no partial output, say which finished outputs were
kept (a multi-file command may have published some), and exit with 130 / 143.
"""

from __future__ import annotations

import ast
import errno
import importlib
import inspect
import json
import os
import re
import signal
import sys

import click

from .. import __version__
from .._shared.errors import InputError

__all__ = ["main", "print_json", "fail"]


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that clean-up code runs as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated()


#: What to do about a file system error, by errno (the sentence follows the path).
_OS_ADVICE = {
    errno.EACCES: "permission denied; check its permissions or choose another path",
    errno.EPERM: "not permitted; check its permissions or choose another path",
    errno.EEXIST: "exists; choose another name (or --force, which replaces only afmscan's own earlier output)",
    errno.ENOENT: "does not exist",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.EISDIR: "is a folder; give a file name",
    errno.ENOSPC: "No space left on the device; free some space or write elsewhere",
    errno.EDQUOT: "disk quota exceeded; free some space or write elsewhere",
    errno.EROFS: "is on a read-only file system; write elsewhere",
    errno.ENAMETOOLONG: "the name is too long for the file system; choose a shorter one",
}

#: Library wording that means a CLI option, and the CLI's own words for it.
_LIBRARY_WORDS = ((re.compile(r";? ?\(?give overwrite=True / --force\)?"), "; use --force to overwrite it"),
                  (re.compile(r"overwrite=True"), "--force"))


def _os_message(exc):
    """A plain sentence for a file system error: the path, what is wrong, what to do (no ``[Errno N]``)."""
    path = exc.filename if exc.filename is not None else exc.filename2
    advice = _OS_ADVICE.get(exc.errno) or (exc.strerror or "").lower() or type(exc).__name__
    if path is None:
        return f"cannot read or write a file: {advice}"
    return f"{os.fsdecode(path)}: {advice}"


def _one_line(exc):
    if isinstance(exc, OSError) and exc.strerror and not isinstance(exc, click.ClickException):
        msg = _os_message(exc)
    else:
        msg = str(exc).strip()
    for pattern, words in _LIBRARY_WORDS:
        msg = pattern.sub(words, msg)
    msg = re.sub(r"\[Errno \d+\] ", "", msg)
    return msg.splitlines()[0] if msg else type(exc).__name__


def _stopped(how):
    """The line for Ctrl-C / SIGTERM: which finished outputs were kept (a rerun needs --force for them)."""
    from .._shared.fileio import kept_outputs  # lazily: `afmscan --help` lists the commands without numpy (<= 0.2 s)

    kept = kept_outputs()
    if not kept:
        return f"afmscan: {how}; no outputs were written (nothing partial was kept)"
    names = ", ".join(os.path.relpath(k) if not os.path.relpath(k).startswith("..") else k for k in kept)
    return (f"afmscan: {how}; kept the outputs finished before it: {names} (a rerun needs --force to replace "
            f"them); nothing partial was kept")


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


#: command -> the module of :mod:`afmscan.cli` that defines it (imported when the command is used)
COMMAND_MODULES = {
    "model": "stage_cmds", "identify": "stage_cmds", "step": "control_cmds", "tune": "study_cmds",
    "fgm-study": "study_cmds", "plan": "plan_cmds", "scan": "plan_cmds", "image": "image_cmd",
    "reconstruct": "recon_cmds", "compare": "compare_cmd", "calibrate": "calibrate_cmd",
    "sample": "sample_cmd", "info": "file_cmds", "convert": "file_cmds", "export": "export_cmd",
    "view": "view_cmd",
}
#: ``afmscan bench`` subcommands: all in ``bench_cmds``
BENCH_MODULE = "bench_cmds"


class _LazyCommands:
    """A click group whose commands live in modules imported on first use (click's documented
    lazy-loading pattern): a command's module imports the library at its top, and only the command
    that runs pays for it (``afmscan info`` does not load numba)."""

    def _module_of(self, name):
        raise NotImplementedError

    def _lazy_names(self):
        raise NotImplementedError

    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(self._lazy_names()))

    def get_command(self, ctx, name):
        if name not in self.commands and self._module_of(name):
            importlib.import_module(f"{__package__}.{self._module_of(name)}")   # registers it on this group
        return super().get_command(ctx, name)

    def format_commands(self, ctx, formatter):
        """The command list of ``--help`` without importing the commands' modules: each short help is
        read from its module's source (what click would show: ``short_help``, else the docstring's
        first sentence)."""
        names = [n for n in self.list_commands(ctx) if n in self.commands or self._module_of(n)]
        if not names:
            return
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = [(n, self.commands[n].get_short_help_str(limit) if n in self.commands
                 else _short_help_in_source(self._module_of(n), n, limit)) for n in names]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def load_all(self):
        """Import every command's module (tests and docs list the whole tree)."""
        for name in self._lazy_names():
            cmd = self.get_command(None, name)
            if isinstance(cmd, _LazyCommands):
                cmd.load_all()
        return self.commands


def _short_help_in_source(module, name, limit):
    """The short help of command ``name`` as click makes it, from the source of ``afmscan.cli.<module>``."""
    path = os.path.join(os.path.dirname(__file__), module + ".py")
    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    for node in ast.walk(tree):
        for dec in getattr(node, "decorator_list", ()):
            if (isinstance(dec, ast.Call) and dec.args and isinstance(dec.args[0], ast.Constant)
                    and dec.args[0].value == name):
                short = next((k.value.value for k in dec.keywords if k.arg == "short_help"
                              and isinstance(k.value, ast.Constant)), None)
                if short:
                    return inspect.cleandoc(short).strip()
                doc = (ast.get_docstring(node) or "").split("\f", 1)[0]
                return click.utils.make_default_short_help(doc, limit).strip()
    return ""


class _Bench(_LazyCommands, click.Group):
    def _module_of(self, name):
        return BENCH_MODULE if name in self._lazy_names() else None

    def _lazy_names(self):
        """The ``@bench.command("name")`` decorators of ``bench_cmds``, read from its source."""
        path = os.path.join(os.path.dirname(__file__), BENCH_MODULE + ".py")
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
        return [dec.args[0].value for node in ast.walk(tree) for dec in getattr(node, "decorator_list", ())
                if isinstance(dec, ast.Call) and isinstance(dec.func, ast.Attribute) and dec.func.attr == "command"
                and isinstance(dec.func.value, ast.Name) and dec.func.value.id == "bench" and dec.args
                and isinstance(dec.args[0], ast.Constant)]


class _Main(_LazyCommands, click.Group):
    """Click group that turns expected errors into one-line messages with exit code 2."""

    def _module_of(self, name):
        return COMMAND_MODULES.get(name)

    def _lazy_names(self):
        return [*COMMAND_MODULES, "bench"]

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

    def _run(self, ctx):
        """Run the command; every expected error becomes one line and its exit status."""
        try:
            return self._invoke_stopping_cleanly(ctx)
        except (InputError, OSError) as exc:
            fail(_one_line(exc))
        except KeyboardInterrupt:
            click.echo(_stopped("interrupted"), err=True)
            sys.exit(130)
        except _Terminated:
            click.echo(_stopped("terminated"), err=True)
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

    def invoke(self, ctx):
        from .._shared import budget, fileio  # lazily: `afmscan --help` lists the commands without numpy (<= 0.2 s)

        saved_env = {k: os.environ.get(k) for k in (budget.MEMORY_ENV, budget.TIME_ENV)}
        old = (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT))
        try:
            signal.signal(signal.SIGTERM, _on_sigterm)
            # Ctrl-C is KeyboardInterrupt even where the parent left SIGINT ignored (a background job)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        except ValueError:                  # not the main thread (e.g. a test runner's)
            old = None
        try:
            with fileio.run_scope(_command_name(ctx)):
                return self._run(ctx)
        finally:
            if old is not None:
                signal.signal(signal.SIGTERM, old[0])
                signal.signal(signal.SIGINT, old[1])
            for k, v in saved_env.items():        # --max-memory/--max-time hold for this run only
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def _command_name(ctx):
    """``afmscan image`` etc.: the command line's words before the first option (for manifests)."""
    words = ["afmscan"]
    for w in [*getattr(ctx, "_protected_args", ()), *ctx.args]:    # click >= 8.2 keeps the command there
        if w.startswith("-"):
            break
        words.append(w)
        if len(words) > 2:
            break
    return " ".join(words)


def print_json(obj):
    """Print ``obj`` as JSON (numpy values converted, no NaN)."""
    from .._shared.jsonutil import json_default  # lazily: `afmscan --help` lists the commands without numpy (<= 0.2 s)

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
    from .._shared import budget  # lazily: `afmscan --help` lists the commands without numpy (<= 0.2 s)

    if max_memory is not None:
        os.environ[budget.MEMORY_ENV] = str(budget.parse_bytes(max_memory, "--max-memory"))
    if max_time is not None:
        os.environ[budget.TIME_ENV] = str(budget.parse_seconds(max_time, "--max-time"))


@main.group("bench", cls=_Bench)
def bench():
    """Benchmarks that print figures (ratios against peers measured in the same run)."""
