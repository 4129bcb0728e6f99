"""The API: scenarios, problems, the evaluator, solves, error messages."""

import _thread
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import castaway


def test_scenario_resolves_as_castaway_check(castaway_bin):
    s = castaway.Scenario.load("scenarios/paper-showcase.toml")
    checked = subprocess.run(
        [str(castaway_bin), "check", "scenarios/paper-showcase.toml"],
        capture_output=True, text=True, check=True,
    ).stdout
    assert s.to_toml() == checked
    d = s.resolved()
    assert d["fleet"]["count"] == 2 and d["name"] == "paper-showcase"


def test_overrides_redraw_and_validate():
    s = castaway.Scenario.load("scenarios/paper-showcase.toml")
    t = s.with_overrides({"fleet.count": 3, "seeds.master": 7})
    assert (t.agents, t.seed) == (3, 7)
    assert t.resolved()["fleet"]["starts"] != s.resolved()["fleet"]["starts"]
    assert s.agents == 2  # unchanged


def test_errors_carry_the_cli_message(castaway_bin, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[fleet]\ncount = 0\n")
    cli = subprocess.run([str(castaway_bin), "check", str(bad)], capture_output=True, text=True)
    assert cli.returncode == 2
    with pytest.raises(castaway.InputError) as e:
        castaway.Scenario.load(str(bad))
    assert str(e.value) in cli.stderr
    assert "fleet.count" in str(e.value)
    with pytest.raises(castaway.InputError, match="fleet.count"):
        castaway.Scenario.load("scenarios/paper-showcase.toml").with_overrides({"fleet.count": 0})
    with pytest.raises(castaway.InputError, match="unknown field"):
        castaway.Scenario.from_toml("[fleet]\ncolor = 1\n")
    with pytest.raises(castaway.InputError, match="built-in solver"):
        castaway.run_mission("scenarios/paper-showcase.toml", solver="no-such-solver", steps=2)


def test_evaluate_equals_every_stored_optimum():
    """The stored optimum's J, to 1e-9·|J| (the tolerance of tests/exact_backends.rs:
    the stored values were computed by earlier builds, a few differ in the last bits)."""
    instances = castaway.load_instances("scenarios/instances")
    checked = exact = 0
    for inst in instances:
        opt = inst.optimum
        if opt is None:
            continue
        e = castaway.Evaluator(inst.problem).evaluate(opt["controls"])
        assert e.feasible, inst.id
        j = opt["objective"]
        assert abs(e.objective - j) <= 1e-9 * max(abs(j), 1e-300), inst.id
        checked += 1
        exact += e.objective == j
    assert checked == sum(i.optimum is not None for i in instances) >= 50
    assert exact >= checked // 2


def test_evaluate_many_matches_evaluate():
    inst = castaway.load_instances("scenarios/instances")[0]
    ev = castaway.Evaluator(inst)
    rng = np.random.default_rng(0)
    lat = inst.problem.lattice(3)
    plans = lat[rng.integers(0, len(lat), size=(200, ev.horizon))]
    plans[::7] *= 10.0  # some beyond the limits
    j, f = ev.evaluate_many(plans)
    for i in range(len(plans)):
        e = ev.evaluate(plans[i])
        assert (j[i], f[i]) == (e.objective, e.feasible)
    assert not f.all() and f.any()
    with pytest.raises(ValueError, match="shape"):
        ev.evaluate_many(np.zeros((3, ev.horizon + 1, 3)))


def test_problem_round_trips_as_a_dict():
    p = castaway.load_instances("scenarios/instances")[3].problem
    q = castaway.Problem.from_dict(p.to_dict())
    assert q == p
    d = p.to_dict()
    d["state"] = np.asarray(d["state"])  # numpy inside the dict
    assert castaway.Problem.from_dict(d) == p
    d["horizon"] = 0
    with pytest.raises(castaway.InputError, match="horizon"):
        castaway.Problem.from_dict(d)


def test_solve_bnb_reaches_the_stored_optimum():
    for inst in castaway.load_instances("scenarios/instances")[:10]:
        r = castaway.solve(inst.problem, solver="bnb")
        assert r.status == "optimal"
        assert r.objective == inst.optimum["objective"]
        assert r.controls.shape == (inst.problem.horizon, 3)
    g = castaway.solve(inst.problem, solver="mcts", budget=50)
    assert g.status in ("time_limit", "optimal", "heuristic")


@pytest.fixture
def default_sigint():
    """Python's own Ctrl-C handler for the test, whatever the process
    inherited: a shell starts background jobs with SIGINT ignored, and
    `interrupt_main` then does nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_interrupts_a_solve(tmp_path, default_sigint):
    """KeyboardInterrupt reaches the caller at once, not at the solve's limit:
    here a planner that never says hello, waited for up to 4 s."""
    silent = tmp_path / "silent.toml"
    silent.write_text(
        'name = "silent"\n[backend.external]\n'
        f'command = ["{sys.executable}", "-c", "import time; time.sleep(5)"]\n'
        "startup_timeout_ms = 4000\nfingerprint = []\n"
    )
    inst = castaway.load_instances("scenarios/instances")[0]
    threading.Timer(0.2, _thread.interrupt_main).start()
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        castaway.solve(inst.problem, solver=str(silent))
    assert time.monotonic() - start < 2.0
