"""Env throughput: CartPole references, the single and the batched ABS env, PPO.

A thin wrapper of ``tire-env bench`` (see :mod:`agents.bench`):
``python scripts/bench_env.py [--json PATH] [--quick] [--no-ppo]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cmd_bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
