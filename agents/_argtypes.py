"""argparse value types shared by the ``tire-env`` sub-commands."""

from __future__ import annotations

import argparse


def seed(text: str) -> int:
    """A seed: an integer in [0, 2^63) (what numpy's generators accept)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed 0 to 2^63-1")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def figure_format(text: str) -> str:
    """A figure file format: png, svg or pdf."""
    from tire_env._plotting import FORMATS

    if text.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(f"{text!r} is not valid; choose one of "
                                         f"{', '.join(FORMATS)}")
    return text.lower()


def dpi(text: str) -> int:
    """A raster resolution in dots per inch, 20 to 1200."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 20 <= value <= 1200:
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed 20 to 1200")
    return value


def add_figure_flags(p: argparse.ArgumentParser, default_format: str | None = "png") -> None:
    """``--format`` and ``--dpi`` of every command that writes figures."""
    from tire_env._plotting import DEFAULT_DPI

    p.add_argument("--format", type=figure_format, default=default_format,
                   metavar="{png,svg,pdf}", help="file format of the figures")
    p.add_argument("--dpi", type=dpi, default=DEFAULT_DPI, metavar="N",
                   help="resolution of PNG figures [dots per inch]")


def vehicle(text: str) -> str:
    """A vehicle preset name or a .toml/.json parameter file (checked now, so a bad file
    is one error naming the flag)."""
    from tire_env.params import get_vehicle

    try:
        get_vehicle(text)
    except (ValueError, TypeError, FileNotFoundError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default (``(default: ...)``) unless it is None, False, an
    empty list or already in the help text."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or "(default" in text or action.default in (
                None, False, [], argparse.SUPPRESS):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL,
                                                     argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """The ``tire-env`` parsers: defaults in the help, and an error is one line naming the
    sub-command and the option (``tire-env compare: error: argument --surfaces: ...``)
    with exit code 2."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")
