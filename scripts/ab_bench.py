"""A/B env throughput of two commits, measured in the same minutes.

On a shared machine absolute figures swing by tens of percent between minutes, so a
speed-up is only meaningful against the old code timed alongside it. Each revision is
exported (``git archive``, the work tree is not touched) and every figure is measured in
a fresh child interpreter per revision, the revisions interleaved round by round; the
report gives the median of each and the ratio of the medians (and the median of the
per-round ratios, which cancels slow drifts in the load).

Figures: ``single_estimated`` / ``single_true`` (``tire_env/ABS-v0``),
``multibody_estimated`` (``world="multibody"``), ``vector_4096_estimated`` (native vector
env) — the loops of :mod:`agents.bench`, imported from each revision.
Run: ``python scripts/ab_bench.py OLD NEW [--rounds 5] [--time 3]
[--figures single_estimated,...] [--json PATH]`` (NEW may be ``WORKTREE`` for the
uncommitted files).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("single_estimated", "single_true", "multibody_estimated", "vector_4096_estimated")

CHILD = """
import json, sys
import gymnasium as gym
import tire_env
from agents.bench import _single, _vector
name, t = sys.argv[1], float(sys.argv[2])
if name.startswith("single_"):
    r = _single(gym.make("tire_env/ABS-v0", observation=name.split("_", 1)[1]), 256, t)
elif name == "multibody_estimated":
    r = _single(gym.make("tire_env/ABS-v0", world="multibody"), 256, t)
elif name.startswith("vector_"):
    _, n, obs = name.split("_")
    env = gym.make_vec("tire_env/ABS-v0", num_envs=int(n),
                       vectorization_mode="vector_entry_point", observation=obs)
    r = _vector(env, int(n), t)
else:
    raise SystemExit(f"unknown figure {name!r}")
print(json.dumps({"file": tire_env.__file__, "rate": r}))
"""


def export(rev: str, into: Path) -> Path:
    """The files of ``rev`` (or the work tree for ``WORKTREE``) as an importable tree."""
    if rev == "WORKTREE":
        return ROOT
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def measure(tree: Path, figure: str, seconds: float) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, figure, str(seconds)], env=env,
                         capture_output=True, text=True, timeout=900, cwd=str(tree))
    if out.returncode != 0:
        raise RuntimeError(f"{figure} at {tree}: {out.stderr.strip().splitlines()[-3:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if not res["file"].startswith(str(tree)):  # the revision, not the installed package
        raise RuntimeError(f"{figure}: imported {res['file']}, expected {tree}")
    return float(res["rate"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--time", type=float, default=3.0, help="seconds per measurement")
    ap.add_argument("--figures", default=",".join(FIGURES))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    figures = args.figures.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"old": export(args.old, Path(tmp) / "old"),
                 "new": export(args.new, Path(tmp) / "new")}
        rates: dict[str, dict[str, list[float]]] = {f: {"old": [], "new": []} for f in figures}
        for r in range(args.rounds):
            for f in figures:
                order = ("old", "new") if r % 2 == 0 else ("new", "old")
                for which in order:
                    rates[f][which].append(measure(trees[which], f, args.time))
            print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    report = {"old": args.old, "new": args.new, "rounds": args.rounds,
              "load_average": os.getloadavg(), "figures": {}}
    for f in figures:
        old, new = rates[f]["old"], rates[f]["new"]
        row = {"old_median": statistics.median(old), "new_median": statistics.median(new),
               "ratio_of_medians": statistics.median(new) / statistics.median(old),
               "median_ratio": statistics.median(n / o for n, o in zip(new, old, strict=True)),
               "old": old, "new": new}
        report["figures"][f] = row
        print(f"{f:>24}: old {row['old_median']:10.0f}  new {row['new_median']:10.0f}  "
              f"new/old {row['ratio_of_medians']:.2f} (per-round {row['median_ratio']:.2f}; "
              f"old {min(old):.0f}–{max(old):.0f}, new {min(new):.0f}–{max(new):.0f})")
    print(f"load average at the end: {report['load_average']}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
