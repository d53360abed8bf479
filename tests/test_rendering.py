"""The render frames: traces every step, actuator bars, axes fitted to the surface, real
time, and no audio device or display warnings."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401

pytest.importorskip("pygame")


def test_traces_are_sampled_every_step_without_render_calls() -> None:
    env = gym.make("tire_env/ABS-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(37):
        env.step(np.array([0.2], dtype=np.float32))
    traces = env.unwrapped._traces
    assert len(traces) == 38  # reset + 37 steps
    assert np.allclose(np.diff(traces.array("t")), env.unwrapped.control_dt)
    env.render()
    env.reset(seed=1)
    assert len(env.unwrapped._traces) == 1
    env.close()


def test_no_traces_without_a_render_mode() -> None:
    env = gym.make("tire_env/ABS-v0")
    assert env.unwrapped._traces is None


def test_render_fps_is_the_control_rate() -> None:
    env = gym.make("tire_env/ABS-v0", control_rate_hz=200.0, render_mode="rgb_array")
    assert env.unwrapped.metadata["render_fps"] == 200
    assert gym.make("tire_env/ABS-v0").unwrapped.metadata["render_fps"] == 100


def _bar_pixel(frame: np.ndarray, y: int) -> tuple[int, ...]:
    return tuple(int(v) for v in frame[y + 6, 25])


def test_traction_frame_draws_the_drive_torque_bar() -> None:
    env = gym.make("tire_env/Traction-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([0.5], dtype=np.float32))
    frame = env.render()
    assert env.unwrapped.world.state.drive > 0.0
    assert _bar_pixel(frame, 400) == (40, 150, 60)  # the drive bar is filled
    abs_env = gym.make("tire_env/ABS-v0", render_mode="rgb_array")
    abs_env.reset(seed=0)
    for _ in range(20):
        abs_env.step(np.array([0.5], dtype=np.float32))
    assert _bar_pixel(abs_env.render(), 400) == (200, 40, 40)  # the brake bar


@pytest.mark.parametrize(("surface", "low", "high"), [("ice", 0.05, 0.1), ("dry_asphalt", 1.2, 2.0)])
def test_mu_axis_fits_the_surface(surface: str, low: float, high: float) -> None:
    env = gym.make("tire_env/ABS-v0", surface=surface, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([0.0], dtype=np.float32))
    env.render()
    top = env.unwrapped._renderer.mu_axis[1]
    assert low < top < high


def test_nice_ticks() -> None:
    from tire_env.envs.rendering import nice_ticks

    assert nice_ticks(0.0, 1.0) == [0.0, 0.5, 1.0]
    assert nice_ticks(0.0, 0.06) == [0.0, 0.02, 0.04, 0.06]
    assert nice_ticks(2.0, 5.0) == [2.0, 3.0, 4.0, 5.0]


def test_no_audio_or_display_warnings_at_the_fd_level() -> None:
    """A fresh process (pygame not yet imported, no SDL variables set) renders both envs
    and runs both checkers; its stderr, captured by the OS, holds no ALSA, XDG or pygame
    banner lines."""
    script = textwrap.dedent("""
        import gymnasium as gym, numpy as np
        import tire_env
        from gymnasium.utils.env_checker import check_env
        for eid in ("tire_env/ABS-v0", "tire_env/Traction-v0"):
            env = gym.make(eid, render_mode="rgb_array")
            env.reset(seed=0)
            env.step(np.array([0.3], dtype=np.float32))
            assert env.render().shape == (480, 800, 3)
            check_env(env.unwrapped, skip_render_check=False)
            env.close()
        print("done")
    """)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SDL_", "PYGAME_")) and k != "XDG_RUNTIME_DIR"}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "done" in proc.stdout
    for marker in ("ALSA", "XDG_RUNTIME_DIR", "cannot find card", "Hello from the pygame"):
        assert marker not in proc.stderr and marker not in proc.stdout
