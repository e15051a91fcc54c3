"""``afmscan view``: the Rerun web viewer on a run's recording, served on 127.0.0.1 only."""

from __future__ import annotations

import click

from ._app import _Terminated, main
from ..viz.rerun_server import view_recording


def serve(path, port, no_browser, err=False):
    """Serve until Ctrl-C or SIGTERM, then say so (shared with ``afmscan image --view``).

    ``err`` prints the URL on stderr (when stdout carries JSON).
    """
    try:
        view_recording(path, port=port, open_browser=not no_browser, announce=lambda m: click.echo(m, err=err))
    except (KeyboardInterrupt, _Terminated):
        click.echo("afmscan: stopped the viewer", err=True)


@main.command("view")
@click.argument("run", type=click.Path())
@click.option("--port", type=click.IntRange(0, 65535), default=None,
              help="Port of the viewer's page on 127.0.0.1 (default 9090, or a free one if it is taken; "
                   "0: any free one).")
@click.option("--no-browser", is_flag=True, help="Only print the URL; do not open a browser.")
def view_cmd(run, port, no_browser):
    """Show RUN (an 'afmscan image' output folder, or an .rrd file) in the Rerun web viewer.

    The viewer and the recording are served on 127.0.0.1 only; the URL is printed and
    opened in the browser. The viewer opens at the start of the run and plays it; in a
    browser without a GPU (software rendering) it may take a minute or two to load.
    Ctrl-C (or SIGTERM) stops the server.
    """
    serve(run, port, no_browser)
