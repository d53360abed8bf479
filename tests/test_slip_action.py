"""The "slip" action mode: the policy sets the target of a PI slip loop.

The mapping of the action to the target, the wrapper being exactly the PI loop with that
target and the lead on the brake, a trained slip-mode policy acting in the plain env as in training, and the
boundaries (native route, discrete actions, log scale, an unbound policy)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents import rl
from agents.classical import PIDSlip, brake_lead
from agents.slip_action import (
    BUILD_UNTIL,
    LOOP_GAINS,
    SLIP_RANGE,
    SlipAction,
    SlipLoop,
    slip_target,
)

ABS = "tire_env/ABS-v0"
QUICK = {"n_steps": 128, "batch_size": 64, "n_epochs": 2}


def test_the_action_sets_the_slip_target_on_a_log_scale() -> None:
    lo, hi = SLIP_RANGE
    assert slip_target(-1.0, "abs") == pytest.approx(-lo, rel=1e-12)
    assert slip_target(1.0, "abs") == pytest.approx(-hi, rel=1e-12)
    assert slip_target(0.0, "abs") == pytest.approx(-math.sqrt(lo * hi), rel=1e-12)
    # equal steps of a are equal ratios of the target
    r1 = slip_target(-0.5, "abs") / slip_target(-1.0, "abs")
    r2 = slip_target(0.0, "abs") / slip_target(-0.5, "abs")
    assert r1 == pytest.approx(r2, rel=1e-12) == pytest.approx((hi / lo) ** 0.25, rel=1e-12)
    assert slip_target(0.3, "traction") == -slip_target(0.3, "abs") > 0
    assert slip_target(7.0, "abs") == slip_target(1.0, "abs")  # clipped
    assert slip_target(np.array([[-3.0]]), "abs") == slip_target(-1.0, "abs")
    with pytest.raises(ValueError, match="finite"):
        slip_target(float("nan"), "abs")


@pytest.mark.parametrize("build", [True, False])
@pytest.mark.parametrize("a", [-0.6, 0.1])
def test_the_wrapper_is_the_pi_loop_with_the_lead_and_the_target_of_the_action(
        a: float, build: bool) -> None:
    """A constant slip action gives, bit for bit, the stop of a PIDSlip at the loop's
    gains with that target, led on the measured torque — after the full brake of the
    pressure build until the estimated slip first reaches BUILD_UNTIL of the target."""
    wrapped = SlipAction(gym.make(ABS, surface="wet_asphalt", initial_speed=12.0))
    wrapped.loop = SlipLoop(wrapped.env, build=build)
    plain = gym.make(ABS, surface="wet_asphalt", initial_speed=12.0)
    action = np.array([a], dtype=np.float32)
    target = slip_target(action, "abs")
    ctrl = PIDSlip(plain, kp=LOOP_GAINS[0], ki=LOOP_GAINS[1])
    tau = plain.unwrapped.vehicle.brake.time_constant
    torque = plain.unwrapped.observation_fields.index("torque")
    o1, _ = wrapped.reset(seed=3)
    o2, info = plain.reset(seed=3)
    ctrl.reset()
    building, built = build, 0
    for k in range(1000):
        o1, r1, t1, tr1, _ = wrapped.step(action)
        slip = ctrl.slip(o2)
        u = ctrl.control(slip, target, ctrl.feedforward(o2), ctrl.speed(o2))
        building = building and abs(slip) < BUILD_UNTIL * abs(target)
        if building:
            u, built = 1.0, built + 1
        else:
            u = brake_lead(u, max(-float(o2[torque]), 0.0), ctrl.dt, tau)
        o2, r2, t2, tr2, info = plain.step(ctrl.encode(u))
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {k}")
        assert (r1, t1, tr1) == (r2, t2, tr2)
        if t1 or tr1:
            break
    assert t1, "the stop did not end within 1000 steps"
    assert (built > 0) == build


def test_the_pressure_build_rises_at_the_modulators_rate_then_hands_over() -> None:
    """Braking from 50 km/h on dry asphalt toward a target of 0.15: the first steps
    raise the brake torque by the hydraulic modulator's build rate × dt each (its rate
    limit, from zero torque), and the build ends at the first step whose estimated slip
    is past half the target; the slip loop's command follows."""
    env = gym.make(ABS, surface="dry_asphalt", initial_speed=50 / 3.6,
                   observation="estimated")
    loop = SlipLoop(env)
    step = env.unwrapped.vehicle.brake.rate_limit * loop.pid.dt  # per control step
    obs, info = env.reset(seed=0)
    loop.reset()
    torques, slips, commands = [], [], []
    for _ in range(40):
        cmd = loop.command(obs, -0.15)
        commands.append(float(cmd[0]))
        slips.append(loop.pid.slip(obs))
        obs, _, _, _, info = env.step(cmd)
        torques.append(info["brake_torque"])
    n = next(i for i, s in enumerate(slips) if abs(s) >= BUILD_UNTIL * 0.15)
    assert n >= 3  # the build lasts several steps
    assert all(c == 1.0 for c in commands[:n]) and commands[n] < 1.0
    np.testing.assert_allclose(np.diff([0.0, *torques[:3]]), step, rtol=1e-9)
    assert not loop._building
    loop.reset()
    assert loop._building


def test_the_lead_brings_a_first_order_brake_to_the_level_in_one_step() -> None:
    dt, tc = 0.01, 0.02
    now, level = 0.2, 0.7
    cmd = brake_lead(level, now, dt, tc)
    # the lag's exact step from now toward cmd lands on the level
    assert now + (cmd - now) * (1.0 - math.exp(-dt / tc)) == pytest.approx(level, rel=1e-12)
    assert brake_lead(level, now, dt, 0.0) == level  # no lag: the level itself
    assert brake_lead(1.5, now, dt, tc) == brake_lead(1.0, now, dt, tc)  # level clipped


def test_the_slip_mode_needs_the_linear_continuous_action() -> None:
    with pytest.raises(ValueError, match="action_type='continuous'"):
        SlipLoop(gym.make(ABS, action_type="discrete"))
    with pytest.raises(ValueError, match="linear action scale"):
        SlipLoop(gym.make(ABS, action_scale="log"))
    with pytest.raises(RuntimeError, match="reset"):
        SlipAction(gym.make(ABS)).step(np.zeros(1, np.float32))


def test_the_native_route_and_dqn_refuse_the_slip_mode(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="native"):
        rl.train("ppo", ABS, 64, tmp_path / "a", vec_env="native", action_mode="slip",
                 progress_bar=False, tensorboard=False, verbose=0)
    with pytest.raises(ValueError, match="discrete valve"):
        rl.train("dqn", ABS, 64, tmp_path / "b", action_mode="slip", progress_bar=False,
                 tensorboard=False, verbose=0)
    from agents.sb3_vec import make_sb3_vec_env

    with pytest.raises(ValueError, match="slip loop"):
        make_sb3_vec_env(ABS, 2, action_mode="slip")


@pytest.fixture(scope="module")
def slip_policy(tmp_path_factory) -> rl.TrainResult:
    return rl.train("ppo", ABS, 256, tmp_path_factory.mktemp("slip"), seed=0,
                    env_kwargs={"observation": "estimated"}, eval_freq=0,
                    checkpoint_freq=256, progress_bar=False, tensorboard=False,
                    hyperparams=QUICK, eval_scenarios=["wet_asphalt@50"],
                    action_mode="slip", verbose=0)


def test_a_slip_mode_policy_acts_in_the_plain_env_as_in_training(
        slip_policy: rl.TrainResult) -> None:
    meta = json.loads(slip_policy.model_path.with_suffix(".json").read_text())
    assert meta["action_mode"] == "slip"
    assert meta["training"]["action_rate_penalty"] == 0.0
    assert "action_scale" not in meta["env_kwargs"]  # the env keeps its linear action
    env = gym.make(ABS, **meta["env_kwargs"])
    unbound = rl.load_policy(slip_policy.model_path)
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="bind it to an env"):
        unbound.act(obs, info)
    policy = rl.load_policy(slip_policy.model_path, env=env)
    # the same stop as the network's slip actions through the training wrapper
    wrapped = SlipAction(gym.make(ABS, **meta["env_kwargs"]))
    o1, _ = wrapped.reset(seed=4)
    o2, info = env.reset(seed=4)
    policy.reset()
    for _ in range(80):
        a, _ = policy.model.predict(o1, deterministic=True)
        o1, *_ = wrapped.step(a)
        o2, _, _, _, info = env.step(policy.act(o2, info))
        np.testing.assert_array_equal(o1, o2)
    assert info["brake_torque"] > 0.0
    # reset() clears the loop's integrator: the same episode again gives the same actions
    res = rl.run_scenarios(policy, env, rl.select_scenarios(ABS, ["wet_asphalt@50"]),
                           seed=10_000)
    again = rl.run_scenarios(policy, env, rl.select_scenarios(ABS, ["wet_asphalt@50"]),
                             seed=10_000)
    assert res == again and res == slip_policy.eval


def test_a_slip_mode_policy_reads_the_truth_with_true_inputs(
        slip_policy: rl.TrainResult) -> None:
    """Bound with true_inputs, the loop reads the same (true) slip the network does."""
    both = gym.make(ABS, observation="both", surface="snow")
    policy = rl.load_policy(slip_policy.model_path, env=both).bind(both, true_inputs=True)
    obs, info = both.reset(seed=1)
    policy.reset()
    for _ in range(30):
        obs, _, _, _, info = both.step(policy.act(obs, info))
    x = policy.inputs(obs, info)
    fields = both.unwrapped.observation_fields
    slip_true = obs[fields.index("slip")]
    assert policy._loop.pid.slip(x) == pytest.approx(float(slip_true))
    assert policy._loop.pid.slip(x) != pytest.approx(float(obs[fields.index("slip_est")]),
                                                     abs=1e-9)


def test_the_slip_mode_starts_with_less_action_noise(slip_policy: rl.TrainResult,
                                                     tmp_path: Path) -> None:
    meta = json.loads(slip_policy.model_path.with_suffix(".json").read_text())
    assert meta["hyperparams"]["policy_kwargs"]["log_std_init"] == rl.SLIP_LOG_STD_INIT
    res = rl.train("ppo", ABS, 64, tmp_path, seed=0, env_kwargs={"observation": "true"},
                   eval_freq=0, checkpoint_freq=0, progress_bar=False, tensorboard=False,
                   hyperparams={**QUICK, "n_steps": 64, "policy_kwargs": {"log_std_init": -0.5}},
                   eval_scenarios=["snow@50"], action_mode="slip", verbose=0)
    meta = json.loads(res.model_path.with_suffix(".json").read_text())
    assert meta["hyperparams"]["policy_kwargs"] == {"log_std_init": -0.5}  # given: kept
