"""run_mission against `castaway run`, Python planners, determinism."""

import csv
import io
import subprocess

import numpy as np
import pytest

import castaway

TIMES = ("wall_us", "cpu_us")


def untimed(text):
    rows = list(csv.reader(io.StringIO(text)))
    drop = [i for i, h in enumerate(rows[0]) if h in TIMES]
    return [[c for i, c in enumerate(r) if i not in drop] for r in rows]


@pytest.mark.parametrize(
    "scenario,solver,seed,steps",
    [
        ("scenarios/paper-showcase.toml", "bnb", 1, 600),
        ("scenarios/faults/paper-showcase-robust-random-dropout.toml", "bnb", 4, 300),
        ("scenarios/replayed-drifters.toml", "greedy", 2, 100),
    ],
)
def test_run_mission_is_castaway_run_row_for_row(castaway_bin, tmp_path, scenario, solver, seed, steps):
    out = tmp_path / "run"
    subprocess.run(
        [str(castaway_bin), "run", scenario, "--solver", solver, "--seed", str(seed),
         "--steps", str(steps), "--out", str(out)],
        check=True, capture_output=True,
    )
    r = castaway.run_mission(scenario, solver=solver, seed=seed, steps=steps, out=tmp_path / "py")
    for t in ("agents", "targets", "measurements", "plans"):
        assert r.csv[t] == (out / f"{t}.csv").read_text(), t
        assert (tmp_path / "py" / f"{t}.csv").read_text() == r.csv[t]
    assert untimed(r.csv["solves"]) == untimed((out / "solves.csv").read_text())
    assert r.agents["step"].max() == steps
    assert r.frames()["targets"].shape[0] == (steps + 1) * len(r.metrics["rmse_per_target"])


def test_same_seed_same_rows_other_seed_other_rows():
    a = castaway.run_mission("scenarios/paper-showcase-robust.toml", seed=3, steps=80)
    b = castaway.run_mission("scenarios/paper-showcase-robust.toml", seed=3, steps=80)
    c = castaway.run_mission("scenarios/paper-showcase-robust.toml", seed=4, steps=80)
    assert a.csv["targets"] == b.csv["targets"] and a.csv["agents"] == b.csv["agents"]
    assert a.csv["targets"] != c.csv["targets"]


def test_a_python_planner_flies_and_its_exceptions_are_failed_solves():
    calls = []

    def planner(problem):
        calls.append(problem.step)
        if problem.step == 5 and problem.agent == 0:
            raise ValueError("planted failure")
        return castaway.solve(problem, solver="bnb").controls

    r = castaway.run_mission("scenarios/paper-showcase.toml", planner=planner, seed=1, steps=20, name="py-bnb")
    ref = castaway.run_mission("scenarios/paper-showcase.toml", solver="bnb", seed=1, steps=5)
    s = r.solves
    failed = np.flatnonzero(s["status"] == "failed")
    assert list(failed) == [10]  # step 5, agent 0 (two agents per step)
    assert "ValueError: planted failure" in s["error"][10] and "Traceback" in s["error"][10]
    assert s["fallback"][10] != "none"
    assert set(s["solver"]) == {"py-bnb"}
    assert len(calls) == 40
    # Until the failure the Python planner (bnb through solve) flies bnb's mission.
    n = len(ref.agents["x"]) - 2
    assert np.array_equal(r.agents["x"][:n], ref.agents["x"][:n])


def test_keyboard_interrupt_in_a_planner_stops_the_mission():
    def planner(problem):
        if problem.step == 3:
            raise KeyboardInterrupt
        return np.zeros((1, 3))

    with pytest.raises(KeyboardInterrupt):
        castaway.run_mission("scenarios/paper-showcase.toml", planner=planner, steps=50)


def test_bad_planner_returns_are_failed_solves_not_crashes():
    r = castaway.run_mission("scenarios/paper-showcase.toml", planner=lambda p: "north", steps=3)
    assert set(r.solves["status"]) == {"failed"}
    r = castaway.run_mission("scenarios/paper-showcase.toml", planner=lambda p: np.full((9, 3), 1.0), steps=2)
    assert "controls for a horizon" in r.solves["error"][0]
