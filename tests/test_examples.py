"""Every script in examples/ runs in its quick mode and checks its own result."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
EXPECT = {  # a line each script prints about its result
    "quickstart.py": "efficiency",
    "compare_controllers.py": "compare_controllers.png",
    "train_ppo_sb3.py": "efficiency",
    "evaluate_shipped_policy.py": "ppo",
    "custom_surface.py": "loose_gravel: peak μ",
    "estimate_from_csv.py": "mean load",
    "vector_env.py": "stops",
    "vehicle_from_file.py": "stop",
}


def test_every_example_is_listed():
    assert {p.name for p in EXAMPLES} <= set(EXPECT)


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_in_quick_mode(script, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(script), "--quick"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert EXPECT[script.name] in proc.stdout, proc.stdout
