"""What the slip action mode's inner loop can reach: each candidate loop given the true
peak slip of the surface under the wheel as its target (a perfect supervisor), on the
held-out scenarios of the ABS training (estimated observations, the car's hydraulic
brake). The measurement behind :data:`agents.slip_action.LOOP_GAINS`.

    .venv/bin/python scripts/slip_loop_ceiling.py [--json PATH]

Loops: ``pid_slip``'s gains (K_p 4, K_i 40) and the oracle's (1, 10), each without and
with the lead on the brake lag read from the measured hub torque
(:func:`agents.classical.brake_lead`); the oracle itself (true slip, its feed-forward of
the peak-holding torque) for reference.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LOOPS = {"pid gains (4, 40)": (4.0, 40.0, False), "pid gains + lead": (4.0, 40.0, True),
         "oracle gains (1, 10)": (1.0, 10.0, False), "oracle gains + lead": (1.0, 10.0, True)}


class PerfectSupervisor:
    """The slip mode's loop (:class:`agents.slip_action.SlipLoop`) at the given gains, on
    the estimates, whose target is the true peak slip."""

    def __init__(self, env, kp: float, ki: float, lead: bool):
        from agents.slip_action import SlipLoop

        self.loop = SlipLoop(env, gains=(kp, ki), lead=lead)

    def reset(self) -> None:
        self.loop.reset()

    def act(self, obs, info):
        return self.loop.command(obs, info["true"]["slip_peak"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    import gymnasium as gym
    import numpy as np

    from agents import rl
    from agents.classical import make_controller

    env = gym.make("tire_env/ABS-v0", observation="estimated")
    scenarios = rl.EVAL_SCENARIOS["tire_env/ABS-v0"]
    out: dict[str, dict[str, float]] = {}
    for name, (kp, ki, lead) in LOOPS.items():
        res = rl.run_scenarios(PerfectSupervisor(env, kp, ki, lead), env, scenarios)
        out[name] = {k: float(v["efficiency"] or 0.0) for k, v in res.items()}
    res = rl.run_scenarios(make_controller("oracle", env), env, scenarios)
    out["oracle"] = {k: float(v["efficiency"] or 0.0) for k, v in res.items()}
    names = list(out)
    print("| scenario | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for sc in scenarios:
        print(f"| {sc.label} | " + " | ".join(f"{out[n][sc.label]:.3f}" for n in names) + " |")
    print("| mean | " + " | ".join(f"{np.mean(list(out[n].values())):.3f}" for n in names)
          + " |")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
