"""The Gymnasium environment (stitchsim.env): spaces, the checker, reproducibility, vector
env, grasp, truncation, frames, and the aim policy against the library's planner."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stitchsim.env as stitch_env
from stitchsim.env import (
    ENV_ID,
    MAX_CENTRE_MOVE_MM,
    StitchEnv,
    aim_policy,
    observation_field,
)
from stitchsim.errors import InputError
from stitchsim.insertion import simulate
from stitchsim.planning.planners import OpenLoopPlanner
from stitchsim.planning.runner import perturbed
from stitchsim.scenario import load_scenario
from stitchsim.studies.robustness import PARAMETERS, sample_perturbations

ROOT = Path(__file__).resolve().parents[1]
BLOCK_10X10 = ROOT / "scenarios" / "block_10x10.toml"
GRASP_3X10 = ROOT / "scenarios" / "countertraction" / "block_3x10.toml"


def random_episode(env: gymnasium.Env, seed: int, options: dict | None = None
                   ) -> tuple[list[np.ndarray], list[float], dict]:
    """A random-policy episode: the action space seeded with ``seed``."""
    observation, info = env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    observations, rewards = [observation], []
    while True:
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            return observations, rewards, info


def test_registered_with_the_10x10_default_and_float32_spaces():
    env = gymnasium.make(ENV_ID)
    assert Path(env.unwrapped.nominal.source).resolve() == BLOCK_10X10.resolve()
    assert env.observation_space.shape == (16,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,)
    np.testing.assert_array_equal(env.action_space.high, [MAX_CENTRE_MOVE_MM] * 2)
    observation, _ = env.reset(seed=0)
    assert observation.dtype == np.float32
    scenario = env.unwrapped.scenario
    # at reset: the needle centre on the surface, the tip at the entry, nothing moved
    np.testing.assert_allclose(observation_field(observation, "centre_mm"),
                               [scenario.bite.centre_x_mm, scenario.tissue.height_mm],
                               rtol=1e-6)
    np.testing.assert_allclose(observation_field(observation, "tip_mm"),
                               scenario.entry_point_mm, rtol=1e-6)
    np.testing.assert_array_equal(observation_field(observation, "needle_force_N"), [0, 0])
    env.close()


def test_check_env_passes():
    env = StitchEnv(max_steps=3)
    check_env(env, skip_render_check=True)
    env.close()
    # with the jaws in action and observation, and with the render check
    for env in (gymnasium.make(ENV_ID, scenario=GRASP_3X10, max_steps=3).unwrapped,
                gymnasium.make(ENV_ID, render_mode="rgb_array", max_steps=3,
                               render_width=160, render_height=120).unwrapped):
        check_env(env)
        env.close()


def test_seeded_random_episode_is_reproducible():
    options = {"tissue_spread": 0.1, "bite_spread_mm": 2.0}
    env = gymnasium.make(ENV_ID, max_steps=4)
    first = random_episode(env, seed=7, options=options)
    scenario = env.unwrapped.scenario
    second = random_episode(env, seed=7, options=options)
    assert env.unwrapped.scenario == scenario
    for a, b in zip(first[0], second[0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert first[1] == second[1]
    assert first[2]["truncated_reason"] == "step_limit"
    # another seed draws another tissue and bite, and so another episode
    other = random_episode(env, seed=8, options=options)
    assert env.unwrapped.scenario != scenario
    assert not np.array_equal(other[0][-1], first[0][-1])
    env.close()


def test_reset_draws_tissue_within_the_spread():
    env = StitchEnv(tissue_spread=0.2, bite_spread_mm=1.5)
    nominal = env.nominal
    for seed in range(3):
        env.reset(seed=seed)
        drawn = env.scenario
        for name in ("lam_MPa", "mu_MPa", "thickness_mm"):
            ratio = getattr(drawn.tissue, name) / getattr(nominal.tissue, name)
            assert 0.8 <= ratio <= 1.2
        assert drawn.tissue.lam_MPa != nominal.tissue.lam_MPa
        assert abs(drawn.bite.centre_x_mm - nominal.bite.centre_x_mm) <= 1.5
    env.reset(seed=0, options={"tissue_spread": 0.0, "bite_spread_mm": 0.0})
    assert env.scenario == nominal
    with pytest.raises(InputError, match="unknown option"):
        env.reset(options={"spread": 0.1})
    env.close()


def test_reset_takes_the_robustness_studys_samples():
    rows = sample_perturbations(2, 0.3, seed=5)
    env = StitchEnv()
    for row in rows:
        _, info = env.reset(seed=0, options={"tissue_changes": row})
        changes = dict(zip(PARAMETERS, row.tolist(), strict=True))
        assert env.scenario == perturbed(env.nominal, changes)
        assert info["tissue_changes"] == changes
    # the changes reach the mechanics (first step): a 30 % higher cutting force pushes
    # harder on the needle, a 30 % stiffer tissue moves the exit marker less
    force, shift = {}, {}
    for name, changes in (("nominal", {}), ("cutting", {"cutting": 0.3}),
                          ("stiffer", {"lam": 0.3, "mu": 0.3})):
        env.reset(seed=0, options={"tissue_changes": changes})
        observation, *_ = env.step(np.zeros(2, dtype=np.float32))
        force[name] = np.linalg.norm(observation_field(observation, "needle_force_N"))
        shift[name] = np.linalg.norm(observation_field(observation,
                                                       "exit_marker_displacement_mm"))
    assert force["cutting"] > 1.2 * force["nominal"]
    assert shift["stiffer"] < 0.8 * shift["nominal"]
    with pytest.raises(InputError, match="needs 5 values"):
        env.reset(options={"tissue_changes": [0.1, 0.2]})
    with pytest.raises(InputError, match="tissue_changes"):
        env.reset(options={"tissue_changes": {"lam": 1.5}})
    with pytest.raises(InputError, match="unknown parameter"):
        env.reset(options={"tissue_changes": {"stiffness": 0.1}})
    env.close()


def test_vector_env_with_two_workers_matches_the_single_env():
    actions = np.array([[0.3, -0.2], [-0.5, 0.1]], dtype=np.float32)
    vector = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, max_steps=2)] * 2)
    try:
        observations, _ = vector.reset(seed=[3, 4])
        assert observations.shape == (2, 16)
        for _ in range(2):
            observations, rewards, terminated, truncated, _ = vector.step(actions)
    finally:
        vector.close()
    assert truncated.all() and not terminated.any()
    single = gymnasium.make(ENV_ID, max_steps=2)
    single.reset(seed=3)
    for _ in range(2):
        observation, reward, *_ = single.step(actions[0])
    single.close()
    # the autoreset of the vector env comes on the next step, so these are the last steps
    np.testing.assert_array_equal(observations[0], observation)
    assert rewards[0] == reward


def test_a_step_moves_the_centre_by_the_action_and_reward_is_the_aim_miss():
    env = StitchEnv(max_steps=5, aim_miss_weight=0.5)
    observation, _ = env.reset(seed=0)
    centre = observation_field(observation, "centre_mm")
    observation, reward, terminated, truncated, info = env.step(
        np.array([0.3, -0.25], dtype=np.float32))
    new_centre = observation_field(observation, "centre_mm")
    np.testing.assert_allclose(new_centre, centre + [0.3, -0.25], rtol=0, atol=1e-5)
    marker = observation_field(observation, "exit_marker_mm")
    radius = observation_field(observation, "radius_mm")[0]
    miss = abs(np.linalg.norm(marker - new_centre) - radius)
    assert info["aim_miss_mm"] == pytest.approx(miss, abs=1e-4)
    assert reward == pytest.approx(-0.5 * info["aim_miss_mm"])
    assert info["steps_kind"] == "cut" and not terminated and not truncated
    # the tissue pushes on the needle once it cuts
    assert np.linalg.norm(observation_field(observation, "needle_force_N")) > 0
    env.close()


def test_a_failed_solve_truncates_with_the_reason_and_the_last_state():
    # SVK, which softens in compression (neo-Hookean, the default, takes this jump)
    svk = load_scenario("scenarios/block_10x10.toml").with_values(**{"tissue.material": "svk"})
    env = StitchEnv(svk, max_steps=5)
    start, _ = env.reset(seed=0)
    # clipped to a 1 mm jump of the centre at the first step: the entry tears
    observation, reward, terminated, truncated, info = env.step(
        np.array([5.0, -0.25], dtype=np.float32))
    np.testing.assert_array_equal(env.driver.centre_mm,
                                  observation_field(start, "centre_mm") + [1.0, -0.25])
    assert truncated and not terminated
    assert info["truncated_reason"] == "numerical_failure" and "step 1" in info["message"]
    np.testing.assert_array_equal(observation, start)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))
    env.close()


def test_grasp_scenario_adds_the_jaws_to_action_and_observation():
    env = StitchEnv(GRASP_3X10, max_steps=2)
    assert env.action_space.shape == (4,)
    assert env.observation_space.shape == (20,)
    observation, _ = env.reset(seed=0)
    np.testing.assert_array_equal(observation_field(observation, "grasp_offset_mm"), [0, 0])
    observation, *_ = env.step(np.array([0.0, 0.0, -0.5, 0.25], dtype=np.float32))
    np.testing.assert_allclose(observation_field(observation, "grasp_offset_mm"),
                               [-0.5, 0.25], atol=1e-6)
    assert np.linalg.norm(observation_field(observation, "grasp_force_N")) > 0
    action = aim_policy(observation)
    assert action.shape == (4,) and action.dtype == np.float32
    np.testing.assert_array_equal(action[2:], [0, 0])
    env.close()


def test_aim_policy_puts_the_marker_on_the_circle_within_the_rate_limit():
    env = StitchEnv()
    observation = env.observation_space.sample() * 0
    fields = {"centre_mm": [25.0, 100.0], "exit_marker_mm": [16.0, 100.5],
              "radius_mm": [8.88]}
    for name, value in fields.items():
        observation[stitch_env.OBSERVATION_FIELDS[name]] = value
    action = aim_policy(observation)
    centre = np.array(fields["centre_mm"]) + action
    assert np.linalg.norm(np.array(fields["exit_marker_mm"]) - centre) == pytest.approx(
        8.88, abs=1e-5)
    # it aims at the marker extrapolated by its last move
    observation[stitch_env.OBSERVATION_FIELDS["exit_marker_mm"]] = [15.8, 100.3]
    observation[stitch_env.OBSERVATION_FIELDS["exit_marker_step_mm"]] = [0.2, 0.2]
    np.testing.assert_allclose(aim_policy(observation), action, atol=1e-6)
    observation[stitch_env.OBSERVATION_FIELDS["exit_marker_mm"]] = [10.0, 100.0]
    observation[stitch_env.OBSERVATION_FIELDS["exit_marker_step_mm"]] = [0.0, 0.0]
    action = aim_policy(observation)
    assert np.linalg.norm(action) == pytest.approx(MAX_CENTRE_MOVE_MM, rel=1e-6)
    env.close()


def test_the_marker_step_is_the_markers_move_over_the_last_step():
    env = StitchEnv(max_steps=3)
    observation, _ = env.reset(seed=0)
    np.testing.assert_array_equal(observation_field(observation, "exit_marker_step_mm"), [0, 0])
    for _ in range(2):
        before = observation_field(observation, "exit_marker_mm")
        observation, *_ = env.step(aim_policy(observation))
        step = observation_field(observation, "exit_marker_step_mm")
        np.testing.assert_allclose(step, observation_field(observation, "exit_marker_mm")
                                   - before, atol=2e-5)
    assert np.linalg.norm(step) > 1e-3  # the tissue moves under the needle
    env.close()


def test_render_returns_the_renderers_frame():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array", max_steps=2, render_width=160,
                         render_height=120)
    observation, _ = env.reset(seed=0)
    start = env.render()
    env.step(aim_policy(observation))
    after = env.render()
    env.close()
    for frame in (start, after):
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        assert frame.std() > 10  # a picture, not a blank
    assert not np.array_equal(start, after)
    # the renderer's size rules are checked when the env is made, not at the first frame
    with pytest.raises(InputError, match="render_height"):
        StitchEnv(render_mode="rgb_array", render_height=48)
    StitchEnv(render_height=48).close()  # no renderer, no rule


@pytest.mark.slow
def test_zero_actions_are_the_unplanned_insertion_and_the_plan_replays():
    """The env's steps are the library's insertion: zero increments give ``simulate``'s
    unplanned exit, and the open-loop plan's centre increments give the plan's exit."""
    scenario = load_scenario(BLOCK_10X10)
    for planner in (None, OpenLoopPlanner()):
        result = simulate(scenario, planner)
        # one env step per pose of the path (cut, creep, exit), in float64
        start = np.array([[scenario.bite.centre_x_mm, scenario.tissue.height_mm]])
        increments = np.diff(np.vstack([start, result.path.centre_mm]), axis=0)
        env = StitchEnv(scenario)
        env.reset(seed=0)
        for increment in increments:
            _, _, terminated, truncated, info = env.step(increment)
            assert not truncated, info
            if terminated:
                break
        env.close()
        assert terminated and env.steps_taken == len(increments)
        assert info["exit_error_mm"] == pytest.approx(result.exit_error_mm, abs=1e-6)


def _aim_policy_episode(scenario) -> tuple[bool, dict]:
    env = StitchEnv(scenario)
    observation, _ = env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(aim_policy(observation))
    env.close()
    assert not terminated or reward == -info["exit_error_mm"]
    return terminated, info


def test_aim_policy_meets_the_open_loop_plans_tolerance():
    """The planner solves each step for trial centres, the policy sees the marker after
    each step and extrapolates it by its last move: on 10x10 it ends within the plan's
    0.05 mm tolerance, as the open-loop plan does (without the extrapolation: 0.18 mm)."""
    scenario = load_scenario(BLOCK_10X10)
    planned = simulate(scenario, OpenLoopPlanner()).exit_error_mm
    terminated, info = _aim_policy_episode(scenario)
    assert terminated and planned < 0.05
    assert info["exit_error_mm"] < 0.05, info


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 26 asks the aim policy to end at the open-loop "
                   "plan's exit error to 1e-6 mm; a float32 observation resolves a 100 mm "
                   "coordinate to 8e-6 mm, and a policy sees the marker only after each "
                   "step: it ends at 0.028 mm on 10x10")
def test_aim_policy_reproduces_the_open_loop_plan_to_1e_6_mm():
    scenario = load_scenario(BLOCK_10X10)
    planned = simulate(scenario, OpenLoopPlanner()).exit_error_mm
    terminated, info = _aim_policy_episode(scenario)
    assert terminated
    assert info["exit_error_mm"] == pytest.approx(planned, abs=1e-6)
