"""The ``tire-env report`` sub-command (wired into :mod:`agents.cli` by ``register``).

    tire-env report [--quick] [--check] [--render] [--only NAME ...] [--skip NAME ...]
                    [--list] [--jobs N] [--root DIR]

See :mod:`agents.results` for what each flag does and ``docs/architecture.md`` for how
to add an experiment.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``report`` flags."""
    p.add_argument("--quick", action="store_true",
                   help="rerun the quick variants and compare them with the published "
                        "numbers (writes nothing)")
    p.add_argument("--check", action="store_true",
                   help="compare instead of writing; exit 1 when a published number is off "
                        "by more than its tolerance or a generated table was edited")
    p.add_argument("--render", action="store_true",
                   help="only rewrite the tables from docs/results/*.json (no experiment runs)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="these experiments only")
    p.add_argument("--skip", nargs="+", metavar="NAME", help="all but these experiments")
    p.add_argument("--list", action="store_true", help="list the experiments and exit")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="worker processes for the scenario suites (same numbers; default 1)")
    p.add_argument("--root", metavar="DIR", default=None,
                   help="repository root holding docs/ and README.md (default: this checkout)")


def run(args: argparse.Namespace) -> int:
    """Handler of ``report``; returns the exit code."""
    from agents import results

    prog = getattr(args, "prog", "tire-env report")
    root = Path(args.root) if args.root else results.ROOT
    if not (root / "docs").is_dir():
        print(f"{prog}: error: --root {str(root)!r} has no docs/ directory (the results "
              "command runs in a checkout of the repository)", file=sys.stderr)
        return 2
    exps = results.experiments()
    if not 1 <= args.jobs <= 64:
        print(f"{prog}: error: --jobs {args.jobs} must be between 1 and 64", file=sys.stderr)
        return 2
    from agents import experiments

    experiments.JOBS = args.jobs
    if args.list:
        for name, exp in exps.items():
            kind = ("checked" if exp.checked else "not checked") if exp.run else "tables only"
            print(f"{name:16s} {kind:12s} {exp.title}")
        return 0
    try:
        out = results.report(root=root, quick=args.quick, check=args.check,
                             render_only=args.render, only=args.only, skip=args.skip,
                             progress=lambda s: print("  " + s, flush=True))
    except ValueError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    for p in out.written:
        print(f"wrote {p.relative_to(root) if p.is_relative_to(root) else p}")
    if args.check or args.quick:
        for line in out.problems:
            print(f"  OFF: {line}")
        total = sum(out.timings.values())
        if out.problems:
            print(f"{len(out.problems)} published figure(s) do not reproduce ({total:.0f} s); "
                  "regenerate with `tire-env report --only NAME` and commit the result")
            return 1 if args.check else 0
        print(f"every published figure checked reproduces ({len(out.timings)} experiments, "
              f"{total:.0f} s)")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``report`` to the ``tire-env`` sub-parsers; returns its parser."""
    p = subparsers.add_parser(
        "report", help="rerun the experiments behind every published table; write or "
                       "--check docs/results/ and the tables")
    add_arguments(p)
    p.set_defaults(handler=run, prog=p.prog)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.cmd_report``: the sub-command on its own."""
    parser = argparse.ArgumentParser(prog="tire-env report")
    add_arguments(parser)
    args = parser.parse_args(argv)
    args.prog = parser.prog
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
