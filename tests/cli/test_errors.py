"""Bad input is exit 2 with one line; a bug (any other exception, even a ValueError) is exit 1."""

import click
from click.testing import CliRunner

from afmscan.cli import main


def _add(name, exc):
    @main.command(name, hidden=True)
    def _cmd():
        raise exc
    return name


def test_input_error_is_exit_2_and_a_bug_is_exit_1(monkeypatch):
    from afmscan._shared.errors import InputError

    try:
        for name, exc, code, word in ((_add("_t-input", InputError("bad --size")), None, 2, "error: bad --size"),
                                      (_add("_t-value", ValueError("operands could not be broadcast")), None, 1,
                                       "internal error"),
                                      (_add("_t-os", FileNotFoundError(2, "No such file", "x.npy")), None, 2,
                                       "x.npy")):
            monkeypatch.delenv("AFMSCAN_DEBUG", raising=False)
            r = CliRunner().invoke(main, [name])
            assert r.exit_code == code, (name, r.output)
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and word in lines[0] and "Traceback" not in r.output
    finally:
        for n in ("_t-input", "_t-value", "_t-os"):
            main.commands.pop(n, None)


def test_debug_shows_the_traceback(monkeypatch):
    _add("_t-bug", ZeroDivisionError("oops"))
    try:
        monkeypatch.setenv("AFMSCAN_DEBUG", "1")
        r = CliRunner().invoke(main, ["_t-bug"])
        assert r.exit_code == 1 and isinstance(r.exception, ZeroDivisionError)
    finally:
        main.commands.pop("_t-bug", None)


def test_every_command_is_a_thin_module():
    import inspect

    import afmscan.cli as cli
    for name, cmd in main.load_all().items():
        mod = inspect.getmodule(cmd.callback)
        assert mod.__name__.startswith("afmscan.cli."), name
    for group in [c for c in main.commands.values() if isinstance(c, click.Group)]:
        assert group.commands
    assert cli.main is main


def test_an_error_in_clean_up_after_a_signal_is_still_the_stop(monkeypatch):
    """SIGTERM during ``compare`` once ended in "internal error: ImportError": the clean-up after the
    signal failed (a module half imported when it came). The run was stopped, not broken."""
    from afmscan.cli._app import _Terminated

    def stopped_then_broken(signal_exc):
        def run():
            try:
                raise signal_exc
            finally:
                raise ImportError("cannot import name 'x' from partially initialized module 'distributed'")
        return run

    monkeypatch.delenv("AFMSCAN_DEBUG", raising=False)
    try:
        for name, sig, code, word in (("_t-term", _Terminated(), 143, "terminated"),
                                      ("_t-int", KeyboardInterrupt(), 130, "interrupted")):
            main.command(name, hidden=True)(stopped_then_broken(sig))
            r = CliRunner().invoke(main, [name])
            assert r.exit_code == code, r.output
            assert word in r.stderr and "internal error" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    finally:
        for n in ("_t-term", "_t-int"):
            main.commands.pop(n, None)
