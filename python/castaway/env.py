"""Multi-agent and single-agent environments over castaway's closed loop.

* :func:`parallel_env` — a PettingZoo ``ParallelEnv``: one agent per drone
  (``"drone_0"``, …). Actions are the 3-level lattice controls
  (``Discrete(27)``, index into :meth:`CastawayParallelEnv.lattice`) or, with
  ``actions="continuous"``, accelerations (``Box(3)``, clipped to the
  per-axis limit). The observation of a drone is a fixed-size ``Box``
  (:func:`observation`): its own state and, per slot, the fused estimate and
  covariance of one castaway it is assigned (padded, with a mask). The reward
  is shared: −Σ_j tr(P_j) of the fused covariances after the step; ``infos``
  hold the step's GOSPA, lost targets, separation and the drone's solve row,
  and at the end the mission metrics (timings left out, so that infos are
  deterministic).
* :func:`single_agent` — a Gymnasium ``Env`` of one drone; the other drones
  are flown by a named solver.

A drone's action is its first control; the rest of its horizon is braking
toward hover (the plan the other drones plan against). Every plan is
verified like any backend's: one that breaks a limit or comes closer than
the collision distance is replaced by the harness's fallback (recorded in
the solve row). :meth:`CastawayParallelEnv.planner_actions` gives the
actions of the configured solver (``bnb`` by default) at this step, each
against the plans of the drones before it; an action equal to its proposal
flies the solver's whole plan, so stepping with them reproduces
``castaway run`` with the same seed exactly.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core

try:  # PettingZoo and Gymnasium are optional (pip install castaway[env]).
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised without the extras
    gymnasium = None
    spaces = None

try:
    from pettingzoo import ParallelEnv
except ImportError:  # pragma: no cover
    ParallelEnv = object

#: Values per castaway slot: mask, x − x_drone, y − y_drone, vx, vy, P_xx, P_xy, P_yy, tr(P).
SLOT = 9
#: Values of the drone's own part: x, y, z, vx, vy, vz.
OWN = 6
TIMING_KEYS = ("solve_time_us", "solve_cpu_us", "solve_pipe_us", "deadline_misses")


def observation(
    state: np.ndarray, means: np.ndarray, covs: np.ndarray, max_targets: int
) -> np.ndarray:
    """The observation of one drone (float32, length ``6 + 9·max_targets``):
    its state, then one slot per assigned castaway (the first
    ``max_targets``): 1, position relative to the drone, velocity, P_xx,
    P_xy, P_yy and tr(P) of the fused estimate; empty slots are zeros."""
    obs = np.zeros(OWN + SLOT * max_targets, dtype=np.float32)
    obs[:OWN] = state
    for i in range(min(len(means), max_targets)):
        m, p = means[i], covs[i]
        o = OWN + SLOT * i
        obs[o : o + SLOT] = (
            1.0,
            m[0] - state[0],
            m[1] - state[1],
            m[2],
            m[3],
            p[0, 0],
            p[0, 1],
            p[1, 1],
            np.trace(p),
        )
    return obs


def problem_observation(problem: _core.Problem, max_targets: int) -> np.ndarray:
    """:func:`observation` of the drone of an MPC problem (its state and its
    cluster's fused estimates): what the environments observe, so a policy
    trained in them can plan through ``run_mission(planner=...)``."""
    return observation(problem.state, problem.target_means, problem.target_covs, max_targets)


def _name(a: int) -> str:
    return f"drone_{a}"


class _Core:
    """The mission, the action mapping and the observations shared by both environments."""

    def __init__(
        self,
        scenario: Union[_core.Scenario, str],
        solver: str,
        actions: str,
        steps: Optional[int],
        max_targets: Optional[int],
        record: bool,
        solvers_dir: str,
    ) -> None:
        if actions not in ("discrete", "continuous"):
            raise _core.InputError(
                f"actions: `{actions}` is not one of `discrete`, `continuous`"
            )
        self.scenario = (
            scenario if isinstance(scenario, _core.Scenario) else _core.Scenario.load(scenario)
        )
        self.solver, self.kind, self.steps = solver, actions, steps
        self.record, self.solvers_dir = record, solvers_dir
        self.max_targets = max_targets or self.scenario.targets
        self.mission = self._new(None)
        self._snap()
        self.lattice = self.mission.lattice(3)
        self.max_accel = self.mission.max_accel
        self.assigned: List[List[int]] = [[] for _ in range(self.scenario.agents)]
        self.proposed: Dict[int, Tuple[Any, np.ndarray]] = {}
        self.result: Optional[Any] = None

    def _new(self, seed: Optional[int]) -> _core.Mission:
        return _core.Mission(
            self.scenario,
            solver=self.solver,
            seed=seed,
            steps=self.steps,
            record=self.record,
            solvers_dir=self.solvers_dir,
        )

    def reset(self, seed: Optional[int]) -> None:
        self.mission = self._new(seed)
        self.result = None
        self.proposed = {}
        self._snap()
        self._begin()

    def _snap(self) -> None:
        self.snapshot = (self.mission.agent_states(), *self.mission.fused())

    def _begin(self) -> None:
        assigned = self.mission.begin_step()
        if assigned is not None:
            self.assigned = assigned

    def action_space(self):
        if self.kind == "discrete":
            return spaces.Discrete(len(self.lattice))
        a = np.float32(self.max_accel)
        return spaces.Box(-a, a, shape=(3,), dtype=np.float32)

    def observation_space(self):
        n = OWN + SLOT * self.max_targets
        return spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)

    def observe(self, a: int) -> np.ndarray:
        states, means, covs = self.snapshot
        ids = self.assigned[a]
        return observation(states[a], means[ids], covs[ids], self.max_targets)

    def control(self, a: int, action: Any) -> np.ndarray:
        """The first control an action stands for (the proposal's own when it is the proposal)."""
        if a in self.proposed:
            proposed_action, control = self.proposed[a]
            if np.array_equal(np.asarray(action), np.asarray(proposed_action)):
                return control
        if self.kind == "discrete":
            return self.lattice[int(action)]
        u = np.asarray(action, dtype=np.float64).reshape(3)
        return np.clip(u, -self.max_accel, self.max_accel)

    def planner_actions(self) -> Dict[int, Any]:
        """The configured solver's action per flying drone at this step."""
        self.proposed = {}
        out = {}
        for a, controls, _problem in self.mission.propose():
            u = controls[0]
            if self.kind == "discrete":
                d = np.abs(self.lattice - u).sum(axis=1)
                action: Any = int(np.argmin(d))
            else:
                action = u.astype(np.float32)
            self.proposed[a] = (action, u)
            out[a] = action
        return out

    def step(self, actions: Dict[int, Any]) -> Dict[str, Any]:
        controls = {a: self.control(a, act) for a, act in actions.items()}
        self.mission.step(controls)
        self.proposed = {}
        figures = self.mission.step_metrics()
        self._snap()
        if self.mission.done:
            self.result = self.mission.finish()
        else:
            self._begin()
        return figures

    def infos(self, a: int, figures: Dict[str, Any]) -> Dict[str, Any]:
        info = {k: figures[k] for k in ("trace_sum", "trace_pos_sum", "gospa", "lost", "min_separation")}
        for row in figures.get("solves", []):
            if row["agent"] == a:
                info["solve"] = {
                    k: row[k] for k in ("solver", "status", "fallback", "objective", "applied_objective")
                }
        if self.result is not None:
            info["mission"] = {
                k: v for k, v in self.result.metrics.items() if k not in TIMING_KEYS
            }
        return info


class CastawayParallelEnv(ParallelEnv):
    """PettingZoo parallel environment of one castaway mission (module docs)."""

    metadata = {"name": "castaway_v0", "render_modes": []}

    def __init__(
        self,
        scenario: Union[_core.Scenario, str],
        solver: str = "bnb",
        actions: str = "discrete",
        steps: Optional[int] = None,
        max_targets: Optional[int] = None,
        record: bool = True,
        solvers_dir: str = "solvers",
    ) -> None:
        self._c = _Core(scenario, solver, actions, steps, max_targets, record, solvers_dir)
        self.possible_agents = [_name(a) for a in range(self._c.scenario.agents)]
        self.agents: List[str] = []
        self._action_spaces = {n: self._c.action_space() for n in self.possible_agents}
        self._observation_spaces = {n: self._c.observation_space() for n in self.possible_agents}
        self.render_mode = None

    @staticmethod
    def _index(name: str) -> int:
        return int(name.rsplit("_", 1)[1])

    def observation_space(self, agent: str):
        return self._observation_spaces[agent]

    def action_space(self, agent: str):
        return self._action_spaces[agent]

    @property
    def lattice(self) -> np.ndarray:
        """The controls of the Discrete actions, shape (27, 3)."""
        return self._c.lattice

    @property
    def mission(self) -> _core.Mission:
        """The underlying :class:`castaway.Mission`."""
        return self._c.mission

    def result(self):
        """The finished mission (:class:`castaway.MissionResult`), once truncated."""
        from . import MissionResult

        return None if self._c.result is None else MissionResult(self._c.result)

    def _live(self) -> List[str]:
        active = self._c.mission.active() if not self._c.mission.done else [True] * len(self.possible_agents)
        return [n for n in self.possible_agents if active[self._index(n)]]

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        self._c.reset(seed)
        if seed is not None:
            for i, n in enumerate(self.possible_agents):
                self._action_spaces[n].seed(seed + i)
        self.agents = self._live()
        obs = {n: self._c.observe(self._index(n)) for n in self.agents}
        return obs, {n: {} for n in self.agents}

    def planner_actions(self) -> Dict[str, Any]:
        """The configured solver's actions at this step (module docs)."""
        return {_name(a): act for a, act in self._c.planner_actions().items()}

    def step(self, actions: Dict[str, Any]):
        given = {self._index(n): act for n, act in actions.items() if n in self.agents}
        figures = self._c.step(given)
        done = self._c.mission.done
        before = list(self.agents)
        after = [] if done else self._live()
        reward = -float(figures["trace_sum"])
        obs = {n: self._c.observe(self._index(n)) for n in before}
        rewards = {n: reward for n in before}
        terminations = {n: (n not in after and not done) for n in before}
        truncations = {n: done for n in before}
        infos = {n: self._c.infos(self._index(n), figures) for n in before}
        self.agents = after
        return obs, rewards, terminations, truncations, infos

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None


def parallel_env(scenario: Union[_core.Scenario, str], **kwargs: Any) -> CastawayParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``scenario`` (see :class:`CastawayParallelEnv`)."""
    return CastawayParallelEnv(scenario, **kwargs)


class CastawaySingleAgentEnv(gymnasium.Env if gymnasium else object):
    """Gymnasium environment of one drone (``agent``); the other drones are
    flown by ``solver``. Observation, actions and reward as in the parallel env."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: Union[_core.Scenario, str],
        agent: int = 0,
        solver: str = "bnb",
        actions: str = "discrete",
        steps: Optional[int] = None,
        max_targets: Optional[int] = None,
        record: bool = False,
        solvers_dir: str = "solvers",
    ) -> None:
        self._c = _Core(scenario, solver, actions, steps, max_targets, record, solvers_dir)
        if not 0 <= agent < self._c.scenario.agents:
            raise _core.InputError(f"agent {agent} is outside 0..{self._c.scenario.agents}")
        self.agent = agent
        self.action_space = self._c.action_space()
        self.observation_space = self._c.observation_space()
        self.render_mode = None

    @property
    def mission(self) -> _core.Mission:
        return self._c.mission

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._c.reset(seed)
        return self._c.observe(self.agent), {}

    def step(self, action: Any):
        figures = self._c.step({self.agent: action})
        done = self._c.mission.done
        flying = done or self._c.mission.active()[self.agent]
        obs = self._c.observe(self.agent)
        reward = -float(figures["trace_sum"])
        info = self._c.infos(self.agent, figures)
        return obs, reward, not flying, done, info


def single_agent(scenario: Union[_core.Scenario, str], **kwargs: Any) -> CastawaySingleAgentEnv:
    """A Gymnasium ``Env`` of one drone of ``scenario`` (see :class:`CastawaySingleAgentEnv`)."""
    return CastawaySingleAgentEnv(scenario, **kwargs)


def policy_planner(policy: Any, max_targets: int, lattice: Optional[np.ndarray] = None):
    """A ``run_mission(planner=...)`` callable from a policy ``policy(obs) ->
    action`` trained in these environments: each drone's observation is
    :func:`problem_observation` of its problem; a Discrete action is a
    ``lattice`` index; the first control is completed by braking."""

    def plan(problem: _core.Problem) -> np.ndarray:
        action = policy(problem_observation(problem, max_targets))
        if lattice is not None:
            u = lattice[int(np.asarray(action).reshape(-1)[0])]
        else:
            u = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -problem.max_accel, problem.max_accel)
        return u.reshape(1, 3)

    return plan
