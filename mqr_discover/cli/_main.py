"""The ``mqr-discover`` command group and :func:`main`, where errors are handled, once (see
the package docstring)."""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading
import warnings
from types import FrameType
from typing import Any, NoReturn

import click

from reference_model import InputError

from .._io import reading_inputs
from ._anomaly import predict_anomaly
from ._calibrate import calibrate
from ._common import Terminated, fail, one_line
from ._explain import explain
from ._generate import generate
from ._relabel import relabel
from ._sindy import fit_sindy
from ._sweep import sweep
from ._tracks import tracks


class _SigintError(Exception):
    """A Ctrl-C (SIGINT) inside a command, carried past click (which would print an empty line
    and abort with exit code 1) to :func:`main`: one line and exit code 130."""


class _Group(click.Group):
    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            raise _SigintError from exc


@click.group(
    cls=_Group,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
)
@click.version_option(package_name="mqr-discover")
def cli() -> None:
    """Model discovery and validation for magnetic Quincke rollers in a rotating field."""


for _command in (
    generate,
    relabel,
    fit_sindy,
    predict_anomaly,
    calibrate,
    tracks,
    sweep,
    explain,
):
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


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second signal must not stop the cleanup
    raise Terminated(128 + signum)


def _os_error(exc: OSError) -> str:
    """``[Errno N] reason: path`` (the path unquoted), or what the error says."""
    if exc.strerror and exc.filename:
        errno = f"[Errno {exc.errno}] " if exc.errno is not None else ""
        name = exc.filename
        return (
            f"{errno}{exc.strerror}: {os.fsdecode(name) if isinstance(name, str | bytes) else name}"
        )
    return str(exc) or type(exc).__name__


def _internal_error(exc: BaseException) -> None:
    if os.environ.get("MQR_DISCOVER_TRACEBACK"):
        raise exc
    click.echo(
        f"mqr-discover: internal error (a bug, not your input): {type(exc).__name__}: "
        f"{one_line(exc)}; rerun with MQR_DISCOVER_TRACEBACK=1 and report the traceback",
        err=True,
    )
    sys.exit(EXIT_INTERNAL_ERROR)


#: Exit code of an internal error (a bug).
EXIT_INTERNAL_ERROR = 1


#: Exit code of a command stopped by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: The line a Ctrl-C leaves.
INTERRUPTED = "mqr-discover: interrupted (Ctrl-C); partial output removed"


def interrupted() -> NoReturn:
    """Report a Ctrl-C on one line of stderr and exit with :data:`EXIT_INTERRUPTED`."""
    sys.stderr.write(INTERRUPTED + "\n")
    sys.stderr.flush()
    sys.exit(EXIT_INTERRUPTED)


def entry_point() -> None:
    """The ``mqr-discover`` executable: :func:`main` in a process that ends with it."""
    try:
        main()
    except KeyboardInterrupt:  # between the handlers of main
        interrupted()
    finally:
        # Everything still alive dies with the process: exempting it from the interpreter's
        # last garbage collection saves 0.2-0.4 s a command once the compiled kernels are
        # loaded (bench/startup.py). Outputs are closed and flushed by then.
        gc.freeze()


def main(argv: list[str] | None = None) -> None:
    """Entry point: click's own usage errors are also reported on one line, with exit code 2;
    warnings (e.g. rollers outside a model's training range) are one line each. A failing
    file system (full disk, no permission) is one line with exit code 2; SIGTERM removes
    partial outputs as Ctrl-C does and exits with 143."""
    warnings.showwarning = _show_warning
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        args = sys.argv[1:] if argv is None else list(argv)
        with reading_inputs():
            cli.main(args=args, prog_name="mqr-discover", standalone_mode=False, obj=args)
    except (InputError, FileExistsError) as exc:
        fail(one_line(exc))
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.UsageError as exc:
        fail(exc.format_message().replace("\n", " "))
    except (_SigintError, KeyboardInterrupt):
        interrupted()
    except click.Abort as exc:
        if isinstance(exc.__cause__, KeyboardInterrupt):  # while click parsed the options
            interrupted()
        click.echo("mqr-discover: aborted", err=True)
        sys.exit(1)
    except Terminated as exc:
        click.echo(f"mqr-discover: terminated (SIGTERM); {exc.outcome}", err=True)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(exc.code or 1))  # outputs are cleaned up; skip the slow interpreter teardown
    except OSError as exc:
        fail(_os_error(exc))
    except MemoryError:
        fail("out of memory: use fewer rollers per run")
    except Exception as exc:  # a bug: say so, never as the user's bad input
        _internal_error(exc)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
