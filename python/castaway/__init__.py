"""castaway from Python.

The MPC problem of the castaway harness, its one true-objective evaluator, the
solver backends, closed-loop missions and (in :mod:`castaway.env`) PettingZoo
and Gymnasium environments. Everything runs in the Rust crate; this package
wraps it and re-implements nothing.

>>> import castaway
>>> s = castaway.Scenario.load("scenarios/paper-showcase.toml")
>>> r = castaway.run_mission(s, solver="bnb", seed=1, steps=50)
>>> round(r.metrics["avg_trace"], 4) > 0
True
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Dict, Optional, Union

from . import _core
from ._core import (
    CODE_HASH,
    CastawayError,
    Evaluation,
    Evaluator,
    InputError,
    Instance,
    Mission,
    Problem,
    Scenario,
    SimulationError,
    SolveResult,
    builtin_solvers,
    load_instances,
    solve,
)
from ._util import parse_csv

__version__ = _core.__version__

__all__ = [
    "CODE_HASH",
    "CastawayError",
    "Evaluation",
    "Evaluator",
    "InputError",
    "Instance",
    "Mission",
    "MissionResult",
    "Problem",
    "Scenario",
    "SimulationError",
    "SolveResult",
    "builtin_solvers",
    "load_instances",
    "run_mission",
    "solve",
]

TABLES = ("agents", "targets", "measurements", "solves", "plans")


class MissionResult:
    """A finished mission: ``metrics`` (summary.json's), ``scenario`` (the
    resolved scenario as run), ``solver``, ``seed``, and the per-step tables
    ``agents``, ``targets``, ``measurements``, ``solves``, ``plans``
    (``castaway run``'s CSV files) as dicts of numpy columns; :meth:`frames` gives pandas frames."""

    def __init__(self, core: Any) -> None:
        self._core = core
        self.metrics: Dict[str, Any] = core.metrics
        self.scenario: Dict[str, Any] = core.scenario
        self.solver: str = core.solver
        self.seed: int = core.seed
        self.csv: Dict[str, str] = core._csv()
        self.tables = {name: parse_csv(text) for name, text in self.csv.items()}

    @property
    def agents(self):
        return self.tables.get("agents")

    @property
    def targets(self):
        return self.tables.get("targets")

    @property
    def measurements(self):
        return self.tables.get("measurements")

    @property
    def solves(self):
        return self.tables.get("solves")

    @property
    def plans(self):
        return self.tables.get("plans")

    def frames(self) -> Dict[str, Any]:
        """The tables as pandas DataFrames (needs pandas)."""
        import pandas as pd

        return {name: pd.DataFrame(cols) for name, cols in self.tables.items()}

    def __repr__(self) -> str:
        return (
            f"MissionResult(solver={self.solver!r}, seed={self.seed}, "
            f"avg_trace={self.metrics.get('avg_trace')!r})"
        )


def run_mission(
    scenario: Union[Scenario, str, Path],
    solver: str = "bnb",
    planner: Optional[Callable[[Problem], Any]] = None,
    seed: Optional[int] = None,
    steps: Optional[int] = None,
    out: Optional[Union[str, Path]] = None,
    record: bool = True,
    name: Optional[str] = None,
    solvers_dir: str = "solvers",
) -> MissionResult:
    """Runs one closed-loop mission, as ``castaway run``.

    ``solver`` is a solver name (built in or in ``solvers_dir``) or a solver
    file. With ``planner``, a Python callable ``planner(problem) -> controls``
    (an array-like of k <= K rows of accelerations, completed by braking toward
    hover) flies every drone instead; its plans are verified like any
    backend's, and an exception it raises is a ``failed`` solve (the fallback
    flies) with its traceback in the row's ``error``. ``seed`` and ``steps``
    override ``seeds.master`` and ``time.steps``. With ``out`` the usual run
    folder is written. Ctrl-C interrupts the mission (KeyboardInterrupt).
    """
    core = _core.run_mission(
        scenario,
        solver=solver,
        planner=planner,
        seed=seed,
        steps=steps,
        out=None if out is None else str(out),
        record=record,
        name=name,
        solvers_dir=solvers_dir,
    )
    return MissionResult(core)
