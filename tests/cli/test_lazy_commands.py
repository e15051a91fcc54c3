"""The command group imports a command's module when the command is used; ``--help`` lists every
command from the modules' sources, exactly as click lists the imported commands."""

import subprocess
import sys

import click

from afmscan.cli import main
from afmscan.cli._app import COMMAND_MODULES, _short_help_in_source


def test_help_imports_no_command_module():
    code = ("import sys; from afmscan.cli import main\n"
            "for argv in (['--help'], ['bench', '--help']):\n"
            "    try: main(argv)\n"
            "    except SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('afmscan.cli.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "['afmscan.cli._app']"


def test_the_listing_from_source_is_clicks():
    commands = main.load_all()
    assert set(COMMAND_MODULES) | {"bench"} == set(commands)
    groups = [main, commands["bench"]]
    for group in groups:
        for name, cmd in group.commands.items():
            if isinstance(cmd, click.Group):
                continue
            module = cmd.callback.__module__.rsplit(".", 1)[1]
            for limit in (40, 60):
                assert _short_help_in_source(module, name, limit) == cmd.get_short_help_str(limit), name
