"""The ``mqr-discover`` command line: each subcommand parses and validates its options, then
calls one library function and prints what it returns.

Heavy libraries (pysindy, scikit-learn, dask) are imported inside the subcommand that needs
them, so that ``generate`` starts fast.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any

import click

from ._anomaly import predict_anomaly
from ._calibrate import calibrate
from ._common import fail
from ._generate import generate
from ._sindy import fit_sindy


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="mqr-discover")
def cli() -> None:
    """Model discovery and validation for magnetic Quincke rollers in a rotating field."""


for _command in (generate, fit_sindy, predict_anomaly, calibrate):
    cli.add_command(_command)


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    click.echo(f"mqr-discover: warning: {message}", err=True)


def main(argv: list[str] | None = None) -> None:
    """Entry point: click's own usage errors are also reported on one line, with exit code 2;
    warnings (e.g. rollers outside a model's training range) are one line each."""
    warnings.showwarning = _show_warning
    try:
        cli.main(args=argv, prog_name="mqr-discover", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.UsageError as exc:
        fail(exc.format_message().replace("\n", " "))
    except click.Abort:
        click.echo("mqr-discover: aborted", err=True)
        sys.exit(1)
