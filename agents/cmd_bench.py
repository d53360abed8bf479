"""The ``tire-env bench`` sub-command (wired into :mod:`agents.cli` by ``register``).

    tire-env bench [--json PATH] [--quick] [--no-ppo]

Steps per second of CartPole (single and Gymnasium's vector, N = 1024) as references, of
the single ABS env and of the native batched env at N = 64, 1024, 4096 (estimated and
true observations), the physics-only ceiling, PPO training through one env and through
the batched env at N = 64 and 256, and the peak memory of each configuration (every
figure in its own child process). See :mod:`agents.bench` for what each figure means.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``bench`` flags."""
    p.add_argument("--json", metavar="PATH", help="also write every figure to this JSON file")
    p.add_argument("--quick", action="store_true",
                   help="shorter measurements (under a minute; noisier figures)")
    p.add_argument("--no-ppo", action="store_true", help="skip the PPO training figures")


def run(args: argparse.Namespace) -> int:
    """Handler of ``bench``: prints the table, optionally writes the JSON."""
    from agents import bench

    prog = getattr(args, "prog", "tire-env bench")
    if args.json:
        parent = Path(args.json).resolve().parent
        if not parent.is_dir():
            print(f"{prog}: error: --json {args.json!r}: directory {str(parent)!r} does not "
                  "exist", file=sys.stderr)
            return 2

    def progress(name: str, res: dict[str, float]) -> None:
        val = res.get(name)
        print(f"  {name:28s} {val:>14,.0f} steps/s" if val is not None else f"  {name}",
              flush=True)

    print("tire-env bench: each figure in its own process (this takes a few minutes"
          f"{'; --quick' if args.quick else ''})", flush=True)
    try:
        out = bench.run(quick=args.quick, ppo=not args.no_ppo, progress=progress)
    except ImportError as err:
        print(f"{prog}: error: the PPO figures need the [rl] extra ({err}); or pass --no-ppo",
              file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    print(bench.format_report(out))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
        print(f"wrote {args.json}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bench`` to the ``tire-env`` sub-parsers; returns its parser."""
    p = subparsers.add_parser(
        "bench", help="steps/s of the single and batched envs against CartPole, PPO "
                      "throughput, peak memory",
        description=" ".join(__doc__.split("\n\n")[2].split()) if __doc__ else None)
    add_arguments(p)
    p.set_defaults(handler=run, prog=p.prog)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.cmd_bench``: the sub-command on its own."""
    parser = argparse.ArgumentParser(prog="tire-env bench")
    add_arguments(parser)
    args = parser.parse_args(argv)
    args.prog = parser.prog
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
