"""Option types and options shared by the subcommands, and the one-line error exit."""

from __future__ import annotations

import contextlib
import functools
import os
import shlex
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import click

from reference_model import ORIENTATIONS, PLAUSIBLE_RADIUS_M, UM_PER_M, RollerParameters

EXIT_BAD_INPUT = 2

F = TypeVar("F", bound=Callable[..., Any])


class FloatList(click.ParamType):
    """Comma-separated numbers, e.g. ``0.2,0.46,1.5``."""

    name = "LIST"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, tuple):
            return value
        try:
            items = tuple(float(v) for v in str(value).split(",") if v.strip())
        except ValueError:
            self.fail(f"{value!r} is not a comma-separated list of numbers", param, ctx)
        if not items:
            self.fail("the list is empty", param, ctx)
        return items


#: Seeds are recorded in the outputs, whose JSON is read back with integers of at most 20
#: digits (and grids hold int64): 0 to 2^63 - 1.
SEED = click.IntRange(min=0, max=2**63 - 1)


def seed_option(help: str) -> Callable[[F], F]:
    """``--seed``: an integer from 0 to 2^63 - 1, default 0."""
    return click.option("--seed", type=SEED, default=0, show_default=True, help=help)


#: Environment variables that set the thread pools of BLAS and OpenMP libraries when they load.
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; all cores where there is none)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - platforms without sched_getaffinity
        return os.cpu_count() or 1


def _env_cap(name: str, n: int) -> str:
    """``n``, or a lower cap the environment already sets."""
    try:
        current = int(os.environ[name])
    except (KeyError, ValueError):
        return str(n)
    return str(min(n, current)) if current >= 1 else str(n)


@contextlib.contextmanager
def thread_cap(n: int) -> Iterator[None]:
    """Hold every BLAS and OpenMP thread pool to at most ``n`` threads inside the block.

    Libraries already loaded are capped with threadpoolctl (never raised: a pool already
    smaller stays so); libraries loaded inside the block read the environment variables of
    :data:`THREAD_VARIABLES`, set to the cap (or a lower one already set) and restored after.

    Parameters
    ----------
    n : int
        Largest number of threads per pool, >= 1.
    """
    from threadpoolctl import ThreadpoolController

    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    for name in THREAD_VARIABLES:
        os.environ[name] = _env_cap(name, n)
    controller = ThreadpoolController()
    limits = {lib.filepath: min(n, lib.num_threads) for lib in controller.lib_controllers}
    try:
        with controller.limit(limits=limits):
            yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def threads_option(*, pass_value: bool = False) -> Callable[[F], F]:
    """``--threads N``: the command runs with its BLAS and OpenMP thread pools capped at N
    (:func:`thread_cap`); default, the cores this process may use (:func:`usable_cores`).

    Parameters
    ----------
    pass_value : bool
        Also pass ``threads`` to the command (which then sizes its own workers with it);
        otherwise the option is consumed here.
    """

    def decorate(func: F) -> F:
        @functools.wraps(func)
        def run(*args: Any, **kwargs: Any) -> Any:
            n = kwargs["threads"] if pass_value else kwargs.pop("threads")
            if n is None:  # the default, resolved when the command runs
                n = usable_cores()
                if pass_value:
                    kwargs["threads"] = n
            with thread_cap(n):
                return func(*args, **kwargs)

        option = click.option(
            "--threads",
            type=click.IntRange(min=1),
            default=None,
            show_default="the cores this process may use",
            help="Threads of the BLAS and OpenMP libraries (and of the command's own workers, "
            "where it has them); at most N each.",
        )
        return option(run)  # type: ignore[return-value]

    return decorate


def orientation_option(default: str | None, *, what: str) -> Callable[[F], F]:
    """``--orientation sphere|angles``: how the moment's direction is drawn
    (:class:`~reference_model.CampaignDesign` ``orientation``)."""
    return click.option(
        "--orientation",
        type=click.Choice(ORIENTATIONS),
        default=default,
        show_default=default is not None,
        help=f"How {what} draws the moment's direction: sphere, uniform on the sphere (sin "
        "elevation uniform); angles, azimuth and elevation each uniform in angle (more moments "
        "near the poles). The paper says only 'a random orientation', which allows either; "
        "docs/model.md.",
    )


def out_option(help: str, *, required: bool = False) -> Callable[[F], F]:
    """``--out``: the output path."""
    return click.option("--out", type=click.Path(path_type=Path), required=required, help=help)


force_option = click.option(
    "--force", is_flag=True, help="Replace an existing output that this tool wrote."
)

_POSITIVE = click.FloatRange(min=0, min_open=True)
#: The model's default parameters, whose values the help texts show.
_DEFAULTS = RollerParameters()


def physics_options(func: F) -> F:
    """The physical parameters of the model: a parameter file, then single overrides."""
    options = [
        click.option(
            "--parameters",
            "parameters_file",
            type=click.Path(dir_okay=False, path_type=Path),
            help="JSON file with the model parameters: a calibration.json, a dataset's "
            'manifest.json, or {"parameters": {...}} in SI stating each of radius_m, mu_r, '
            "mu_perp, mu_t (field_T optional: each roller's own field). Single options below "
            "override it.",
        ),
        click.option(
            "--mobility",
            type=_POSITIVE,
            help="All three mobilities mu_r = mu_perp = mu_t [1/(N m s)] (default: the "
            f"common mobility {_DEFAULTS.mu_r:g} of the model's defaults).",
        ),
        click.option(
            "--mobility-roll",
            type=_POSITIVE,
            help="Rolling mobility mu_r (in-plane rotation) [1/(N m s)].",
        ),
        click.option(
            "--mobility-slide",
            type=_POSITIVE,
            help="Sliding mobility mu_perp (rotation about z) [1/(N m s)].",
        ),
        click.option(
            "--mobility-translate",
            type=_POSITIVE,
            help="Tangential mobility mu_t (translation) [1/(N m s)].",
        ),
        click.option(
            "--radius-um",
            type=_POSITIVE,
            help=f"Particle radius a [um] (default {_DEFAULTS.radius_m * UM_PER_M:g}).",
        ),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def roller_parameters(opts: dict[str, Any]) -> RollerParameters:
    """The :class:`RollerParameters` that :func:`physics_options` describe.

    Raises
    ------
    ValueError
        For an unreadable parameter file or a value out of range.
    """
    from .._inputs import read_parameters

    base = (
        RollerParameters()
        if opts.get("parameters_file") is None
        else read_parameters(opts["parameters_file"])
    )
    changes: dict[str, float | None] = {}
    if opts.get("mobility") is not None:
        changes.update(mu_r=opts["mobility"], mu_perp=opts["mobility"], mu_t=opts["mobility"])
    for option, name in (
        ("mobility_roll", "mu_r"),
        ("mobility_slide", "mu_perp"),
        ("mobility_translate", "mu_t"),
    ):
        if opts.get(option) is not None:
            changes[name] = opts[option]
    if opts.get("radius_um") is not None:
        changes["radius_m"] = radius_m(opts["radius_um"])
    return base.replace(**changes)


def radius_m(radius_um: float) -> float:
    """``--radius-um`` in metres, refused when it is no plausible particle radius (0.1 to
    100 µm, :data:`~reference_model.PLAUSIBLE_RADIUS_M`), naming the unit likely typed."""
    value = radius_um / UM_PER_M
    if value == 0:
        raise click.BadParameter("is too small to hold in metres", param_hint="--radius-um")
    low, high = (b * UM_PER_M for b in PLAUSIBLE_RADIUS_M)
    if not low <= radius_um <= high:
        hint = ""
        if low <= radius_um * UM_PER_M <= high:
            hint = f": typed in m? ({radius_um:g} m is {radius_um * UM_PER_M:g} um)"
        elif low <= radius_um * 1e-3 <= high:
            hint = f": typed in nm? ({radius_um:g} nm is {radius_um * 1e-3:g} um)"
        raise click.BadParameter(
            f"{radius_um:g} um is outside the {low:g} to {high:g} um of these particles{hint}",
            param_hint="--radius-um",
        )
    return value


class Terminated(SystemExit):
    """Raised in the main thread on SIGTERM, so that partial outputs are cleaned up.

    ``outcome`` is what the message says was left; a command that keeps part of its work (a
    sweep's finished points) sets it before the exception leaves it.
    """

    outcome: str = "partial output removed"


def one_line(message: object) -> str:
    """``message`` as one line: its whitespace runs (newlines included) become one space, and
    characters the terminal cannot encode (a path that is not UTF-8) are escaped."""
    text = " ".join(str(message).split())
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


#: How a result's summary marks a warning line.
WARNING_PREFIX = "warning: "


def echo_summary(text: str) -> None:
    """Print a result's summary: its ``warning: ...`` lines on stderr (as
    ``mqr-discover: warning: ...``, like every warning, whatever ``--quiet`` says), the rest on
    stdout."""
    for line in text.splitlines():
        if line.lstrip().startswith(WARNING_PREFIX):
            warning = line.lstrip()[len(WARNING_PREFIX) :]
            click.echo(f"mqr-discover: warning: {one_line(warning)}", err=True)
        else:
            click.echo(line)


def given_besides(allowed: frozenset[str]) -> list[str]:
    """The options of the running command given on its command line other than the
    parameters named in ``allowed`` (their first flags, sorted): a mode of a command that takes
    fewer options refuses them rather than ignore them."""
    ctx = click.get_current_context()
    return sorted(
        param.opts[0]
        for param in ctx.command.params
        if param.name not in allowed
        and param.name is not None
        and ctx.get_parameter_source(param.name) is click.core.ParameterSource.COMMANDLINE
    )


def fail(message: str) -> NoReturn:
    """Report bad input on one line of stderr and exit with code 2."""
    click.echo(f"mqr-discover: error: {one_line(message)}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def command_line() -> str:
    """The command line of this run, as ``main`` received it (recorded in manifests)."""
    root = click.get_current_context().find_root()
    argv = root.obj if isinstance(root.obj, list) else sys.argv[1:]
    return shlex.join(["mqr-discover", *argv])
