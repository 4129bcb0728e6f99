"""The environments: PettingZoo and Gymnasium API tests, exactness with bnb's plans."""

import numpy as np
import pytest

import castaway

env_mod = pytest.importorskip("castaway.env")
pytest.importorskip("pettingzoo")
from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

SHOWCASE = "scenarios/paper-showcase.toml"


@pytest.mark.parametrize("actions", ["discrete", "continuous"])
def test_parallel_api_and_seed(actions):
    parallel_api_test(env_mod.parallel_env(SHOWCASE, steps=25, actions=actions), num_cycles=25)
    parallel_seed_test(lambda: env_mod.parallel_env(SHOWCASE, steps=25, actions=actions), num_cycles=25)


@pytest.mark.parametrize("actions", ["discrete", "continuous"])
def test_single_agent_env_check(actions):
    check_env(env_mod.single_agent(SHOWCASE, steps=25, actions=actions), skip_render_check=True)


@pytest.mark.parametrize("actions", ["discrete", "continuous"])
def test_bnb_plans_through_the_env_are_castaway_run(actions):
    env = env_mod.parallel_env(SHOWCASE, actions=actions, steps=200)
    env.reset(seed=1)
    total = 0.0
    while env.agents:
        _, rewards, _, truncations, infos = env.step(env.planner_actions())
        total += next(iter(rewards.values()))
    r = env.result()
    ref = castaway.run_mission(SHOWCASE, solver="bnb", seed=1, steps=200)
    for t in ("agents", "targets", "measurements"):
        assert r.csv[t] == ref.csv[t], t
    # The solve rows too (bnb's, not given controls'), times aside.
    for col in ("step", "agent", "solver", "status", "nodes", "evaluations", "objective", "fallback"):
        assert np.array_equal(r.solves[col], ref.solves[col]), col
    m = infos["drone_0"]["mission"]
    assert m["avg_trace"] == ref.metrics["avg_trace"]
    assert np.isclose(-total / (200 * 3), ref.metrics["avg_trace"])


def test_dropouts_terminate_their_agent():
    env = env_mod.parallel_env("scenarios/faults/paper-showcase-robust-dropout.toml", steps=220)
    env.reset(seed=1)
    gone = None
    while env.agents:
        _, _, term, _, _ = env.step({a: 13 for a in env.agents})
        if any(term.values()):
            gone = [a for a, t in term.items() if t]
            step = env.mission.step_index
    assert gone == ["drone_1"] and step == 200


def test_observations_of_problems_match_the_env():
    env = env_mod.single_agent(SHOWCASE, steps=5)
    obs, _ = env.reset(seed=2)
    (a, _, problem), *_ = [p for p in env.mission.propose() if p[0] == 0]
    assert np.array_equal(env_mod.problem_observation(problem, 3), obs)


@pytest.mark.parametrize("record", [False, True])
def test_the_learning_drone_has_its_solve_row(record):
    """Its action is verified like any plan: the info says how (solver
    `given`), whether the mission records its log or not."""
    env = env_mod.single_agent(SHOWCASE, steps=3, record=record)
    env.reset(seed=1)
    *_, info = env.step(env.action_space.sample())
    assert info["solve"]["solver"] == "given"
    assert {"status", "fallback", "objective"} <= info["solve"].keys()
