"""The README and the docs as a user meets them: their code runs as written, their links
resolve, the project stands alone, the import direction of docs/architecture.md holds."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").rglob("*.md"))
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _python_blocks(path: Path) -> list[str]:
    return FENCE.findall(path.read_text())


def _run_blocks(path: Path, tmp_path: Path) -> str:
    """Every python block of a page, in order, in one fresh interpreter (the blocks of a
    page may build on each other, as a reader runs them), from the repository root as a
    reader of a clone would."""
    code = "\n".join(_python_blocks(path))
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{path.name}: {proc.stderr[-2000:]}"
    return proc.stdout


def test_readme_fits_on_a_few_screens():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def test_readme_quickstart_runs_as_written(tmp_path):
    blocks = _python_blocks(ROOT / "README.md")
    assert blocks and len(blocks[0].splitlines()) <= 15, "the quickstart is one short block"
    out = _run_blocks(ROOT / "README.md", tmp_path)
    m = re.search(r"stopped in ([\d.]+) m, efficiency ([\d.]+)", out)
    assert m, out
    assert 30.0 < float(m.group(1)) < 80.0 and 0.5 < float(m.group(2)) <= 1.0


@pytest.mark.parametrize("page", [p for p in PAGES if _python_blocks(p)],
                         ids=lambda p: p.name)
def test_the_python_blocks_of_every_page_run(page, tmp_path):
    _run_blocks(page, tmp_path)


def _links(path: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    return re.findall(r"\]\(([^)\s]+)\)", text)


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_every_relative_link_resolves(path):
    for link in _links(path):
        if re.match(r"[a-z]+:", link) or link.startswith("#"):
            continue
        target = (path.parent / link.split("#")[0]).resolve()
        assert target.exists(), f"{path.relative_to(ROOT)}: {link} does not exist"


def test_every_nav_page_exists_and_every_page_is_in_the_nav():
    nav = re.findall(r":\s*([\w/.-]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M)
    assert nav
    for page in nav:
        assert (ROOT / "docs" / page).is_file(), page
    assert {p.relative_to(ROOT / "docs").as_posix() for p in PAGES} == set(nav)


def _text_files() -> list[Path]:
    out = []
    for d in ("tire_env", "estimators", "agents", "scripts", "tests", "examples", "docs"):
        out += [p for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".md", ".yml")]
    return out + [ROOT / n for n in ("README.md", "CHANGELOG.md", "mkdocs.yml", "Makefile",
                                     "pyproject.toml")]


def test_nothing_cites_a_file_outside_the_repository():
    bad = re.compile("DES" + r"IGN\s*§|\.\./sha" + "red|/work/sha" + "red")  # split: not self
    hits = [f"{p.relative_to(ROOT)}:{i + 1}" for p in _text_files()
            for i, line in enumerate(p.read_text(errors="replace").splitlines())
            if bad.search(line)]
    assert not hits, hits


def _imports(package: str) -> dict[str, set[str]]:
    out = {}
    for path in (ROOT / package).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        out[str(path.relative_to(ROOT))] = names
    return out


def test_estimators_never_import_the_simulator():
    bad = {f: n & {"tire_env", "agents"} for f, n in _imports("estimators").items()
           if n & {"tire_env", "agents"}}
    assert not bad, bad


def test_the_simulator_never_imports_the_agents():
    bad = {f: n & {"agents"} for f, n in _imports("tire_env").items() if "agents" in n}
    assert not bad, bad


def test_the_version_is_set_in_one_place():
    import tire_env

    assert re.fullmatch(r"\d+\.\d+\.\d+", tire_env.__version__)
    tomllib = pytest.importorskip("tomllib")
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in py["project"] and "version" in py["project"]["dynamic"]
    assert py["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "tire_env.__version__"}
    assert "version:" not in (ROOT / "CITATION.cff").read_text().replace("cff-version:", "")


def test_license_and_citation():
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = (ROOT / "CITATION.cff").read_text()
    seed_title = ("Estimation of the Tire Contact Patch Length and Normal Load Using "
                  "Intelligent Tires and Its Application in Small Ground Robot to Estimate "
                  "the Tire-Road Friction")
    assert seed_title in " ".join(cff.split())
    assert "Tire Science and Technology" in cff and "volume: 44" in cff


def test_makefile_passes_torch_index_as_index_url():
    out = subprocess.run(["make", "-n", "-B", "venv", "TORCH_INDEX=https://example.org/whl",
                          "PYTHON=true", "VENV=/nonexistent-venv"], cwd=ROOT,
                         capture_output=True, text=True)
    assert "--index-url https://example.org/whl" in out.stdout, out.stdout + out.stderr
    out = subprocess.run(["make", "-n", "-B", "venv", "PYTHON=true", "VENV=/nonexistent-venv"],
                         cwd=ROOT, capture_output=True, text=True)
    assert "--index-url" not in out.stdout


def test_the_docs_site_builds_strictly(tmp_path):
    """``mkdocs build --strict`` (what CI's ``make docs`` runs): a broken link, a page
    missing from the nav or a docstring mkdocstrings cannot parse fails here too."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(tmp_path / "site")], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
