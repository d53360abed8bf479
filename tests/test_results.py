"""The results command: published figures regenerate, and --check catches an edit."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from agents import cmd_report, results


def _publish(root: Path, only=("curves",)) -> None:
    (root / "docs").mkdir(parents=True, exist_ok=True)
    results.report(root=root, only=list(only))


def _check(root: Path, capsys, *extra: str) -> tuple[int, str]:
    rc = cmd_report.main(["--quick", "--check", "--only", "curves", "--root", str(root),
                          *extra])
    return rc, capsys.readouterr().out


def test_check_passes_on_fresh_results_and_fails_when_a_published_number_is_edited(
        tmp_path, capsys):
    _publish(tmp_path)
    rc, out = _check(tmp_path, capsys)
    assert rc == 0, out

    path = tmp_path / "docs" / "results" / "curves.json"
    doc = json.loads(path.read_text())
    original = doc["data"]["surfaces"]["dry_asphalt@20"]["peak_mu"]
    doc["data"]["surfaces"]["dry_asphalt@20"]["peak_mu"] = original + 1e-5  # within tolerance
    path.write_text(json.dumps(doc))
    rc, out = _check(tmp_path, capsys)
    assert rc == 0, out

    doc["data"]["surfaces"]["dry_asphalt@20"]["peak_mu"] = original + 0.01
    path.write_text(json.dumps(doc))
    rc, out = _check(tmp_path, capsys)
    assert rc == 1
    assert "surfaces/dry_asphalt@20/peak_mu" in out and "tolerance" in out


def test_check_fails_when_a_generated_table_is_edited_by_hand(tmp_path, capsys):
    (tmp_path / "README.md").write_text(
        "# x\n\n<!-- results:curves.table -->\n<!-- /results:curves.table -->\n")
    _publish(tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert "| dry_asphalt |" in readme  # the marked block was written from the JSON
    page = tmp_path / "docs" / "results.md"
    assert "| dry_asphalt |" in page.read_text()
    assert _check(tmp_path, capsys)[0] == 0

    row = next(ln for ln in readme.splitlines() if ln.startswith("| dry_asphalt |"))
    edited = re.sub(r"\d\.\d{3}", "9.999", row, count=1)
    assert edited != row
    (tmp_path / "README.md").write_text(readme.replace(row, edited))
    rc, out = _check(tmp_path, capsys)
    assert rc == 1 and "README.md" in out

    results.report(root=tmp_path, render_only=True)  # --render restores it from the JSON
    assert (tmp_path / "README.md").read_text() == readme
    text = page.read_text()
    page.write_text(text.replace(row, edited))
    rc, out = _check(tmp_path, capsys)
    assert rc == 1 and "docs/results.md" in out


def test_a_missing_published_file_fails_the_check(tmp_path, capsys):
    (tmp_path / "docs").mkdir()
    rc, out = _check(tmp_path, capsys)
    assert rc == 1 and "no published results" in out


def test_bad_names_are_one_line_errors(tmp_path, capsys):
    (tmp_path / "docs").mkdir()
    assert cmd_report.main(["--only", "nope", "--root", str(tmp_path)]) == 2
    assert "nope" in capsys.readouterr().err
    assert cmd_report.main(["--root", str(tmp_path / "missing")]) == 2


def test_tolerances_match_by_pattern_first_match_wins():
    exp = results.Experiment(name="x", title="x", run=None, tables={},
                             tolerances=[("*/eff", 0.01), ("a/*", None)],
                             default_tolerance=0.5)
    assert exp.tolerance("a/eff") == 0.01
    assert exp.tolerance("a/time") is None
    assert exp.tolerance("b/other") == 0.5
    assert results.compare_data(exp, {"a": {"eff": 0.90}}, {"a": {"eff": 0.905}}) == []
    assert results.compare_data(exp, {"a": {"eff": 0.90}}, {"a": {"eff": 0.92}})
    assert results.compare_data(exp, {}, {"b": 1.0})  # a number that was never published


def test_the_published_results_are_complete_and_their_tables_up_to_date():
    exps = results.experiments()
    published = results.load_published(results.ROOT, exps)
    missing = [n for n, e in exps.items() if e.run is not None and e.name != "bench"
               and n not in published]
    assert not missing, f"run `tire-env report --only {' '.join(missing)}`"
    assert results.stale_files(results.ROOT, exps) == [], "run `tire-env report --render`"


def test_registering_a_name_twice_is_refused():
    exp = results.Experiment(name="curves", title="another", run=lambda q: {}, tables={})
    results.experiments()
    with pytest.raises(ValueError, match="twice"):
        results.register(exp)


def test_the_soak_table_shows_its_violations_and_memory():
    from agents.experiments import table_soak

    soak = {"steps": 1000, "episodes": 3, "workers": 2, "wall_seconds": 12.0,
            "wall_seconds_per_1e5_steps": 1200.0, "seconds_per_1e5_steps_per_worker": 2400.0,
            "steps_by_kind": {"single_quasi_static": 500, "single_multibody": 300,
                              "vector": 200},
            "vector_env": "included", "violation_count": 1,
            "violation_counts": {"speed<0": 1}, "rss_mb": [[100.0, 101.0], [99.0, 99.5]],
            "rss_growth_mb": [1.0, 0.5], "peak_rss_mb": [101.0, 99.5],
            "violations": [{"broken": ["speed<0"], "replay": "python scripts/soak.py "
                            "--replay 7:2", "scenario": "ice"}],
            "load_average": [0.5, 1.9], "cpus": 2}
    text = table_soak({"soak": soak})
    assert "**1** {'speed<0': 1}" in text
    assert "50 % / 30 % / 20 %" in text
    assert "100, 101; 99, 100" in text and "+1.0, +0.5" in text
    assert "--replay 7:2" in text
    clean = table_soak({"soak": dict(soak, violation_count=0, violation_counts={},
                                     violations=[])})
    assert "**0**" in clean and "--replay" not in clean
