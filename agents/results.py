"""The results command: every published figure regenerated from its experiment.

    tire-env report                      run every experiment, write docs/results/*.json,
                                         docs/results.md and every marked table in the docs
    tire-env report --quick --check      rerun the cheap experiments' quick variants and fail
                                         when a published number is off by more than its
                                         tolerance (what CI runs)
    tire-env report --check              the same with the full variants
    tire-env report --quick              the quick comparison, printed (exit code 0)
    tire-env report --render             rewrite the tables from the JSON alone (no run)
    tire-env report --only NAME ...      a subset (``--skip`` the opposite; ``--list``)

An experiment is an :class:`Experiment` in the registry (:func:`register`): a name, a
function ``run(quick) -> data`` (nested dicts of numbers, strings and lists), the tables
it renders from that data, and a tolerance per number (:attr:`Experiment.tolerances`).
Its JSON file ``docs/results/NAME.json`` holds the data of the last full run with the
commit and date it was made on; the tables are written only from those files, so no
table is typed by hand.

Where tables appear: ``docs/results.md`` is generated whole (every experiment of the
``"results"`` page, in registry order). Any other Markdown file of the repository (the
README, docs/*.md) may hold a generated block between the markers::

    <!-- results:NAME.TABLE -->
    ...written by tire-env report...
    <!-- /results:NAME.TABLE -->

``--check`` also fails when a marked block or ``docs/results.md`` differs from what the
JSON renders (a table edited by hand). How to add an experiment is in
``docs/architecture.md`` ("Adding a published result").

The quick variant of an experiment must be a *subset* of its full run — the same
scenarios with the same seeds, fewer of them — so that each number it produces is one
that the full run published; the check compares exactly those numbers.
"""

from __future__ import annotations

import datetime as _dt
import fnmatch
import importlib
import json
import math
import re
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
"""The repository root (where ``docs/`` and ``README.md`` live) of this checkout."""

EXPERIMENT_MODULES: tuple[str, ...] = ("agents.experiments",)
"""Modules imported to fill the registry; each calls :func:`register` at import."""

RESULTS_PAGE = "docs/results.md"
RESULTS_DIR = "docs/results"

Data = dict[str, Any]
TableFn = Callable[[Mapping[str, Data]], str]


@dataclass(frozen=True)
class Experiment:
    """One published experiment.

    Attributes:
        name: file stem of its JSON (``docs/results/NAME.json``) and its ``--only`` name.
        title: heading of its section in ``docs/results.md``.
        run: ``run(quick: bool) -> data``. ``quick=True`` must give a subset of the full
            run's numbers, each equal to the full run's (see the module docstring).
            ``None`` for a set of tables that only combines other experiments' data.
        tables: table name → ``render(all_data) -> markdown``; ``all_data`` maps every
            experiment's name to its published data (a table may combine experiments).
        tolerances: ``(pattern, tolerance)`` pairs over the flattened keys of the data
            (``"rows/rule_based|dry_asphalt|100|estimated/efficiency"``; fnmatch
            patterns, first match wins); a tolerance is the largest absolute difference
            ``--check`` accepts, ``None`` means "not checked". A number no pattern
            matches is checked with :attr:`default_tolerance`.
        default_tolerance: tolerance of the numbers no pattern matches.
        checked: whether ``--check`` reruns it (cheap and deterministic). Timings are not.
        page: ``"results"`` (a section of ``docs/results.md``) or ``None`` (only its
            marked blocks, e.g. the benchmarks in ``docs/benchmarks.md``).
        command: the command a user runs to see the same figures alone.
        description: Markdown printed above its tables.
        requires: names of experiments whose data its tables also read.
        figures: optional ``figures(all_data, root) -> [paths]`` writing PNGs from the data
            (full runs only).
    """

    name: str
    title: str
    run: Callable[[bool], Data] | None
    tables: Mapping[str, TableFn]
    tolerances: Sequence[tuple[str, float | None]] = ()
    default_tolerance: float | None = 1e-6
    checked: bool = True
    page: str | None = "results"
    command: str = ""
    description: str = ""
    requires: tuple[str, ...] = ()
    figures: Callable[[Mapping[str, Data], Path], list[Path]] | None = None

    def tolerance(self, key: str) -> float | None:
        """The tolerance of one flattened key (see :attr:`tolerances`)."""
        for pattern, tol in self.tolerances:
            if fnmatch.fnmatchcase(key, pattern):
                return tol
        return self.default_tolerance


_REGISTRY: dict[str, Experiment] = {}


def register(exp: Experiment) -> Experiment:
    """Add ``exp`` to the registry (a name may be registered once); returns it."""
    if not re.fullmatch(r"[a-z][a-z0-9_]*", exp.name):
        raise ValueError(f"experiment name {exp.name!r}: use lower-case letters, digits, _")
    if exp.name in _REGISTRY and _REGISTRY[exp.name] is not exp:
        raise ValueError(f"experiment {exp.name!r} is registered twice")
    for t in exp.tables:
        if not re.fullmatch(r"[a-z][a-z0-9_]*", t):
            raise ValueError(f"table name {t!r} of {exp.name!r}: use lower-case letters, "
                             "digits, _")
    _REGISTRY[exp.name] = exp
    return exp


def experiments() -> dict[str, Experiment]:
    """The registry, filled from :data:`EXPERIMENT_MODULES`, in registration order."""
    for mod in EXPERIMENT_MODULES:
        importlib.import_module(mod)
    return dict(_REGISTRY)


# --- numbers --------------------------------------------------------------------------------


def clean(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars to floats, NaN/inf to None, tuples to lists."""
    if isinstance(obj, Mapping):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    try:
        val = float(obj)
    except (TypeError, ValueError):
        return str(obj)
    if float(val).is_integer() and type(obj).__name__.startswith("int"):
        return int(val)
    return val if math.isfinite(val) else None


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """Leaves of nested dicts/lists by their ``/``-joined path (list items by index)."""
    out: dict[str, Any] = {}
    if isinstance(data, Mapping):
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}/{k}" if prefix else str(k)))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.update(flatten(v, f"{prefix}/{i}" if prefix else str(i)))
    else:
        out[prefix] = data
    return out


def compare_data(exp: Experiment, published: Data, fresh: Data) -> list[str]:
    """The differences beyond tolerance between the fresh numbers and the published ones
    (every number the fresh run produced must be published)."""
    pub = flatten(published)
    problems = []
    for key, val in flatten(fresh).items():
        tol = exp.tolerance(key)
        if tol is None:
            continue
        if key not in pub:
            problems.append(f"{exp.name}: {key} = {val!r} is not published")
            continue
        ref = pub[key]
        if isinstance(val, bool) or isinstance(ref, bool) or not isinstance(val, int | float) \
                or not isinstance(ref, int | float):
            if val != ref:
                problems.append(f"{exp.name}: {key} is {val!r}, published {ref!r}")
            continue
        if abs(val - ref) > tol:
            problems.append(f"{exp.name}: {key} is {val:.6g}, published {ref:.6g} "
                            f"(off by {abs(val - ref):.3g} > tolerance {tol:g})")
    return problems


# --- files ------------------------------------------------------------------------------------


def _commit(root: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip() or "unknown"
    # the results files themselves change with every run; only code counts as dirty
    lines = [ln for ln in dirty.stdout.splitlines()
             if not ln[3:].startswith(("docs/", "README.md"))]
    return rev + ("+dirty" if lines else "")


def json_path(root: Path, name: str) -> Path:
    return root / RESULTS_DIR / f"{name}.json"


def load_published(root: Path, names: Iterable[str]) -> dict[str, Data]:
    """The published data of each experiment that has a JSON file."""
    out = {}
    for name in names:
        p = json_path(root, name)
        if p.is_file():
            out[name] = json.loads(p.read_text())["data"]
    return out


def write_result(root: Path, exp: Experiment, data: Data, wall: float) -> Path:
    p = json_path(root, exp.name)
    p.parent.mkdir(parents=True, exist_ok=True)
    doc = {"experiment": exp.name, "title": exp.title, "command": exp.command,
           "report_command": f"tire-env report --only {exp.name}",
           "commit": _commit(root),
           "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
           "wall_time_s": round(wall, 1), "data": clean(data)}
    p.write_text(json.dumps(doc, indent=1, ensure_ascii=False, sort_keys=False) + "\n")
    return p


# --- rendering --------------------------------------------------------------------------------

MARKER = re.compile(r"(<!-- results:([a-z0-9_]+)\.([a-z0-9_]+) -->\n)(.*?)(<!-- /results:\2\.\3 -->)",
                    re.S)

CODE_FENCE = re.compile(r"(^```.*?^```[^\n]*$)", re.S | re.M)

RESULTS_HEADER = """# Results

Every table on this page is written by `tire-env report` from the JSON files in
`docs/results/` (one per experiment, with the commit and date of the run that made it);
none is typed by hand. `tire-env report --quick --check` (run by CI) reruns the cheap
experiments and fails when a number here is off by more than its tolerance;
`tire-env report --only NAME` regenerates one experiment. The benchmark figures are on
the [benchmarks page](benchmarks.md): timings are not checked.
"""


def render_table(exps: Mapping[str, Experiment], data: Mapping[str, Data], name: str,
                 table: str) -> str:
    """One table as Markdown (a line saying what to run when its data is missing)."""
    exp = exps.get(name)
    if exp is None or table not in exp.tables:
        raise KeyError(f"no table {name}.{table} in the registry")
    own = (name,) if exp.run is not None else ()
    missing = [n for n in (*own, *exp.requires) if n not in data]
    if missing:
        return ("*Not generated yet: run `tire-env report --only "
                f"{' '.join(missing)}`.*\n")
    text = exp.tables[table](data)
    return text if text.endswith("\n") else text + "\n"


def _meta_line(root: Path, exp: Experiment) -> str:
    p = json_path(root, exp.name)
    if not p.is_file():
        return ""
    doc = json.loads(p.read_text())
    return (f"*Data: [`results/{exp.name}.json`](results/{exp.name}.json), commit "
            f"`{doc.get('commit', '?')}`, {doc.get('date', '?')}, "
            f"{doc.get('wall_time_s', 0):g} s.*\n")


def render_results_page(root: Path, exps: Mapping[str, Experiment],
                        data: Mapping[str, Data]) -> str:
    """The whole of ``docs/results.md``."""
    parts = [RESULTS_HEADER]
    for exp in exps.values():
        if exp.page != "results":
            continue
        parts.append(f"\n## {exp.title}\n")
        if exp.description:
            parts.append("\n" + exp.description.strip() + "\n")
        if exp.command:
            parts.append(f"\nSame figures alone: `{exp.command}`; regenerate: "
                         f"`tire-env report --only {exp.name}`.\n")
        for table in exp.tables:
            parts.append("\n" + render_table(exps, data, exp.name, table))
        meta = _meta_line(root, exp)
        if meta:
            parts.append("\n" + meta)
    return "".join(parts)


def markdown_files(root: Path) -> list[Path]:
    """The Markdown files that may hold marked blocks: README.md and docs/**/*.md."""
    files = [root / "README.md"] if (root / "README.md").is_file() else []
    if (root / "docs").is_dir():
        files += sorted(p for p in (root / "docs").rglob("*.md")
                        if p.resolve() != (root / RESULTS_PAGE).resolve())
    return files


def render_blocks(text: str, exps: Mapping[str, Experiment], data: Mapping[str, Data],
                  where: str = "") -> str:
    """``text`` with every marked block replaced by its table."""
    def sub(m: re.Match[str]) -> str:
        try:
            body = render_table(exps, data, m.group(2), m.group(3))
        except KeyError as err:
            raise ValueError(f"{where}: {err.args[0]}") from None
        return m.group(1) + body + m.group(5)

    parts = CODE_FENCE.split(text)  # markers inside fenced code are examples, left alone
    return "".join(p if i % 2 else MARKER.sub(sub, p) for i, p in enumerate(parts))


def rendered_files(root: Path, exps: Mapping[str, Experiment], data: Mapping[str, Data]
                   ) -> dict[Path, str]:
    """Every generated file's text as the published JSON renders it."""
    out = {root / RESULTS_PAGE: render_results_page(root, exps, data)}
    for p in markdown_files(root):
        text = p.read_text()
        new = render_blocks(text, exps, data, str(p.relative_to(root)))
        if new != text:
            out[p] = new
    return out


def stale_files(root: Path, exps: Mapping[str, Experiment]) -> list[str]:
    """Generated files whose text differs from what the JSON renders."""
    data = load_published(root, exps)
    bad = []
    for p, text in rendered_files(root, exps, data).items():
        if not p.is_file() or p.read_text() != text:
            bad.append(str(p.relative_to(root)))
    return bad


def write_docs(root: Path, exps: Mapping[str, Experiment]) -> list[Path]:
    """Rewrite docs/results.md and every marked block from the JSON files."""
    data = load_published(root, exps)
    written = []
    for p, text in rendered_files(root, exps, data).items():
        if not p.is_file() or p.read_text() != text:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
            written.append(p)
    return written


# --- the command ------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What one invocation did: problems found (``--check``) and files written."""

    problems: list[str] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


def select(exps: Mapping[str, Experiment], only: Sequence[str] | None,
           skip: Sequence[str] | None) -> dict[str, Experiment]:
    for n in [*(only or ()), *(skip or ())]:
        if n not in exps:
            raise ValueError(f"experiment {n!r} is not valid; choose from {sorted(exps)}")
    names = list(only) if only else list(exps)
    return {n: exps[n] for n in names if n not in set(skip or ())}


def report(*, root: Path = ROOT, quick: bool = False, check: bool = False,
           render_only: bool = False, only: Sequence[str] | None = None,
           skip: Sequence[str] | None = None,
           progress: Callable[[str], None] | None = None) -> Outcome:
    """Run, check or render (see the module docstring); the CLI's work."""
    say = progress or (lambda s: None)
    exps = experiments()
    chosen = select(exps, only, skip)
    out = Outcome()
    if render_only:
        out.written = write_docs(root, exps)
        return out
    if check or quick:  # --quick alone: the same comparison, reported, never written
        published = load_published(root, chosen)
        for name, exp in chosen.items():
            if not exp.checked or exp.run is None:
                continue
            if name not in published:
                out.problems.append(f"{name}: no published results ({json_path(root, name)})")
                continue
            t0 = time.perf_counter()
            fresh = clean(exp.run(quick))
            out.timings[name] = time.perf_counter() - t0
            found = compare_data(exp, published[name], fresh)
            say(f"{name:16s} {out.timings[name]:6.1f} s  "
                f"{'ok' if not found else f'{len(found)} off'}")
            out.problems += found
        out.problems += [f"{f} differs from what docs/results/*.json renders (edited by "
                         "hand, or not regenerated: run `tire-env report --render`)"
                         for f in stale_files(root, exps)]
        return out
    for name, exp in chosen.items():
        if exp.run is None:
            continue
        t0 = time.perf_counter()
        data = clean(exp.run(False))
        wall = time.perf_counter() - t0
        out.timings[name] = wall
        out.written.append(write_result(root, exp, data, wall))
        say(f"{name:16s} {wall:6.1f} s  wrote {json_path(root, name).relative_to(root)}")
    data_all = load_published(root, exps)
    for exp in chosen.values():
        if exp.figures is not None:
            out.written += exp.figures(data_all, root)
    out.written += write_docs(root, exps)
    return out
