"""The small traps of a first hour, each fixed or refused in one line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from scenario_files import two_robots

import globalcoop as gc
from globalcoop.cli import main

BASE = '[experiment]\nname = "t"\nscenarios = ["case1"]\nseeds = 1\nbudget = 30\n'


def run(tmp_path, text, capsys):
    f = tmp_path / "t.toml"
    f.write_text(text)
    code = main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"])
    return code, capsys.readouterr().err.strip()


def test_constraints_default_to_repair_in_files_as_in_python(tmp_path, capsys):
    code, _ = run(tmp_path, BASE + 'methods = ["sa"]\n', capsys)
    assert code == 0
    exp = gc.load_experiment(tmp_path / "t.toml")
    assert exp.constraints == ("repair",)


def test_a_string_where_a_list_is_expected_is_a_list_of_one_for_every_list_field(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        '[experiment]\nname = "s"\nscenarios = "case1"\nmethods = "sa"\nconstraints = "penalty"\n'
        'guesses = "straight"\nseeds = 1\nbudget = 30\n'
    )
    exp = gc.load_experiment(f)
    assert list(exp.scenarios) == ["case1"] and list(exp.methods) == ["sa"] and exp.constraints == ("penalty",)


def test_methods_may_mix_names_and_option_tables(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text(BASE + 'methods = ["sa", {name = "de", init_size = 8}]\n')
    mixed = gc.load_experiment(f)
    assert mixed.methods == {"sa": {}, "de": {"init_size": 8}}
    tables = gc.Experiment(
        name="t", scenarios=["case1"], seeds=1, budget=30, methods={"sa": {}, "de": {"init_size": 8}}
    )
    assert mixed.fingerprint == tables.fingerprint


@pytest.mark.parametrize(
    ("methods", "needle"),
    [
        ('["CMAES"]', "did you mean 'cmaes'"),
        ('["slsqp-multistrat"]', "did you mean 'slsqp-multistart'"),
        ('["sa", "sa"]', "listed twice"),
        ("[{popsize = 8}]", "'name'"),
    ],
)
def test_method_names_get_a_did_you_mean_in_one_line(tmp_path, capsys, methods, needle):
    code, err = run(tmp_path, BASE + f"methods = {methods}\n", capsys)
    assert code == 2 and len(err.splitlines()) == 1 and needle in err and "field 'methods'" in err


def test_a_heading_in_degrees_is_refused(tmp_path):
    f = tmp_path / "deg.toml"
    f.write_text(
        "dt = 0.1\nsegments = 2\nsegment_duration = 10.0\nsigma_v = 0.025\nsigma_w = 0.035\nsigma_range = 0.05\n"
        "p0_std = [0.1, 0.1, 0.0175]\nv_max = 0.5\nr_min = 0.5\nrho_min = 0.5\n"
        "[[robots]]\nstart = [0.0, 0.0, 90.0]\ngoal = [0.0, 5.0]\n"
        "[[robots]]\nstart = [2.0, 0.0, 1.57]\ngoal = [2.0, 5.0]\n"
    )
    with pytest.raises(gc.ScenarioError, match=r"robot 1: the start heading 90.0 is outside \[-2 pi, 2 pi\]"):
        gc.load_scenario(f)


@pytest.mark.parametrize(("name", "meant"), [("Case1", "case1"), ("crosing-test-0", "crossing-test-0")])
def test_a_misspelt_problem_or_scenario_gets_a_did_you_mean(name, meant):
    with pytest.raises(ValueError, match=f"did you mean '{meant}'"):
        gc.get_problem(name)
    with pytest.raises(ValueError, match=f"field 'scenarios'.*did you mean '{meant}'"):
        gc.Experiment(name="x", scenarios=[name], methods=["sa"], seeds=1, budget=5)


@dataclasses.dataclass(frozen=True)
class NoOptions(gc.Options):
    """No options."""


@pytest.fixture
def scratch_methods():
    """Methods registered by a test are removed after it (other tests list every registered method)."""
    from globalcoop.optimize.registry import REGISTRY

    before = set(REGISTRY.names())
    yield
    for name in set(REGISTRY.names()) - before:
        REGISTRY.remove(name)


def _sphere():
    return gc.FunctionProblem(lambda X: (X**2).sum(axis=1), ([-1.0] * 3, [1.0] * 3), name="sphere3")


def test_a_method_that_swallows_exceptions_still_stops_at_the_budget(scratch_methods):
    @gc.register_method("swallow", NoOptions, "catches everything its objective raises", replace=True)
    def swallow(obj, x0, rng, opts):
        for _ in range(10**6):  # would run a million batches if the budget's stop were an Exception
            try:
                obj(rng.uniform(obj.lower, obj.upper, (4, len(x0))))
            except Exception:
                continue
        return 0, "never here"

    r = gc.minimize(_sphere(), "swallow", budget=40, seed=0)
    assert r.nfev == 40 and r.status == gc.Status.BUDGET_EXHAUSTED


@pytest.mark.parametrize("path", ["evaluate", "evaluate_full", "evaluate_batch", "evaluate_rows"])
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_a_method_that_evaluates_the_problem_directly_is_a_failed_run(scratch_methods, path):
    @gc.register_method("sidestep", NoOptions, "evaluates the problem behind the objective's back", replace=True)
    def sidestep(obj, x0, rng, opts):
        getattr(obj.problem, path)(rng.uniform(obj.lower, obj.upper, (100, len(x0))))
        return 0, "done"

    r = gc.minimize(_sphere(), "sidestep", budget=40, seed=0)
    assert not r.success and r.status == gc.Status.FAILED and "over the budget of 40" in r.message


@pytest.mark.parametrize("name", ["a/b", "x" * 300, "a|b", "a\nb", "a\x00b", "back\\slash"])
def test_a_name_that_would_break_a_file_or_a_table_is_refused(tmp_path, capsys, name):
    with pytest.raises(ValueError, match="name"):
        gc.get_scenario("case1").replace(name=name)
    with pytest.raises(ValueError, match="name"):
        gc.register_problem(name, lambda: None)
    f = tmp_path / "s.toml"
    f.write_text(f"name = {json.dumps(name)}\n" + two_robots(3, 6.0))  # a JSON string is a TOML basic string
    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nscenarios = ["s.toml"]\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n')
    assert main(["run", str(e), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "name" in err[0]
    assert not (tmp_path / "o").exists()


def test_an_arabic_indic_digit_is_no_instance_number():
    with pytest.raises(ValueError, match="unknown"):
        gc.get_problem("line-test-\u0661")


def test_sizes_past_what_fits_are_refused_up_front(tmp_path, capsys):
    with pytest.raises(ValueError, match="count"):
        gc.instances("line", 10**9)
    with pytest.raises(ValueError, match="trials"):
        gc.Experiment(
            name="x",
            scenarios=["case1"],
            methods=["sa"],
            seeds=1,
            budget=5,
            objective={"kind": "monte-carlo", "trials": 10**9},
        )
    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nscenarios = ["case1"]\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n')
    assert main(["run", str(e), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "o"), "--trials", str(10**9)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trials" in err[0]


def test_a_killed_reports_temporary_files_are_cleaned_up_later(tmp_path):
    import os
    import time

    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nproblems = ["pymoo:ackley"]\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n')
    assert main(["run", str(e), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    old, fresh = tmp_path / "o" / ".report.md.abc123.tmp", tmp_path / "o" / ".summary.csv.def456.tmp"
    old.write_text("half")
    fresh.write_text("a live writer's")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    dead = tmp_path / "o" / ".validation.csv.999999999.k3j2.tmp"  # a killed writer's: no such process
    live = tmp_path / "o" / f".report.md.{os.getpid()}.q8w1.tmp"  # a live writer's
    dead.write_text("half")
    live.write_text("being written")
    assert main(["report", str(tmp_path / "o")]) == 0
    assert not old.exists() and fresh.exists() and not dead.exists() and live.exists()
    assert (tmp_path / "o" / "report.md").stat().st_mode & 0o777 == 0o666 & ~_umask()  # not mkstemp's 0600


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_symlink_where_the_lock_should_be_is_refused(tmp_path, capsys):
    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nproblems = ["pymoo:ackley"]\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n')
    (tmp_path / "o").mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "o" / ".lock").symlink_to(victim)
    assert main(["run", str(e), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "symlink" in err[0]
    assert victim.read_text() == "precious"


def test_a_run_has_a_timeout_s_even_for_a_method_that_sleeps(scratch_methods, tmp_path):
    import time

    @gc.register_method("sleeper", NoOptions, "evaluates once, then sleeps", replace=True)
    def sleeper(obj, x0, rng, opts):
        obj(x0[None])
        time.sleep(60)
        return 0, "woke up"

    t0 = time.perf_counter()
    r = gc.minimize(_sphere(), "sleeper", budget=50, seed=0, timeout_s=0.3)
    assert time.perf_counter() - t0 < 5 and r.status == gc.Status.FAILED and "timeout_s = 0.3 s" in r.message
    assert not r.success and r.feasible and r.nfev == 2  # failed, with what it found: the start point
    r = gc.minimize(_sphere(), "sa", budget=10**7, seed=0, timeout_s=0.3)  # a method that keeps evaluating
    assert r.status == gc.Status.FAILED and r.nfev < 10**7
    exp = gc.Experiment(name="limited", problems=["pymoo:ackley"], methods=["sa"], seeds=1, budget=10**7, timeout_s=0.3)
    assert exp.fingerprint != gc.Experiment(**(exp.fields() | {"timeout_s": None})).fingerprint
    gc.run_experiment(exp, tmp_path / "o", quiet=True)
    (rec,) = gc.report.load_runs(tmp_path / "o").to_dict("records")
    assert "timed out" in rec["error"] and not rec["success"]  # recorded as failed; the grid goes on
    with pytest.raises(ValueError, match="timeout_s"):
        gc.Experiment(**(exp.fields() | {"timeout_s": -1}))


def test_latex_and_markdown_cells_escape_what_a_name_may_hold(tmp_path):
    from globalcoop.report.tables import md_cell

    name = "a$b#c~d^e{f}g%h&i_j"
    gc.register_problem(name, _sphere, replace=True)  # a problem of one's own: no trajectory to draw
    try:
        e = tmp_path / "e.toml"
        e.write_text(f'[experiment]\nname = "e"\nproblems = ["{name}"]\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n')
        assert main(["run", str(e), "--out", str(tmp_path / "o"), "--quiet"]) == 0
        assert main(["report", str(tmp_path / "o")]) == 0
        tex = (tmp_path / "o" / "summary.tex").read_text()
        assert r"a\$b\#c\textasciitilde{}d\textasciicircum{}e\{f\}g\%h\&i\_j" in tex
        assert name not in tex
    finally:
        from globalcoop.catalogue import _PROBLEMS

        _PROBLEMS.remove(name)
    assert md_cell("a|b\nc") == r"a\|b c"
    with pytest.raises(ValueError, match="register_method: name"):
        gc.register_method("bad|name", NoOptions, "a pipe would split a table's row")


def test_an_option_a_method_ignores_is_refused_for_it():
    pytest.importorskip("optuna")
    assert [o.name for o in gc.method_options("optuna:tpe")] == ["batch"]
    assert "sigma0" in [o.name for o in gc.method_options("optuna:cmaes")]
    with pytest.raises(ValueError, match="'sigma0' does nothing for 'optuna:tpe'"):
        gc.minimize(_sphere(), "optuna:tpe", budget=5, seed=0, options={"sigma0": 0.1})


def _kill_when_writing(args: list[str], folder: Path, attempts: int = 5) -> list[Path]:
    """Start ``globalcoop ARGS`` in a real process and SIGKILL it while one of its atomic writes is open.

    Returns the temporary files the killed process left. A process that ends
    before it was caught writing is started again, up to ``attempts`` times.
    """
    import os
    import signal
    import subprocess
    import sys
    import time

    code = "import sys; from globalcoop.cli import main; sys.exit(main(sys.argv[1:]))"
    for _ in range(attempts):
        proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        marker, deadline = f".{proc.pid}.", time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            left = [p for p in folder.iterdir() if p.name.endswith(".tmp") and marker in p.name]
            if left:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait()
                return [p for p in folder.iterdir() if p.name.endswith(".tmp")]
        proc.kill()
        proc.wait()
    raise AssertionError(f"never caught {args[0]} writing in {attempts} attempts")


@pytest.mark.parametrize("command", ["report", "validate"])
def test_a_report_or_validation_killed_in_a_write_loses_nothing_and_is_cleaned_up(tmp_path, command):
    """A real process killed (SIGKILL) with a file half-written: every file it had written stays whole, and the
    next run of the command removes what it left."""
    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nscenarios = ["case1"]\nmethods = ["sa"]\nseeds = 2\nbudget = 30\n')
    out = tmp_path / "o"
    assert main(["run", str(e), "--out", str(out), "--quiet"]) == 0
    args = [command, str(out)] + (["--trials", "40"] if command == "validate" else [])
    assert main(args) == 0
    whole = {p.name: p.read_bytes() for p in out.iterdir() if p.suffix in (".md", ".csv", ".tex", ".json")}
    pictures = sorted(p.name for p in out.glob("*.png"))
    left = _kill_when_writing(args, out)
    assert left  # the killed writer's temporary file is there ...
    for name, data in whole.items():  # ... and nothing it replaced is half of anything
        assert (out / name).read_bytes() == data, name
    assert all((out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in pictures)
    assert main(args) == 0
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name in whole} == whole


@pytest.mark.parametrize("limit", [1e-9, 1e-6])
def test_a_limit_that_passes_before_the_first_evaluation_is_a_failed_run_not_a_traceback(limit):
    """Issue 36: the alarm rang before the block that catches it (``TimeLimitReached`` escaped from minimize)."""
    import signal

    before = signal.getsignal(signal.SIGALRM)
    r = gc.minimize(_sphere(), "de", budget=10**6, seed=0, timeout_s=limit)
    assert r.status == gc.Status.FAILED and f"timeout_s = {limit:g} s" in r.message and not r.success
    assert signal.getsignal(signal.SIGALRM) == before  # the caller's handler is back


def _hangs():
    import time

    def f(X):
        time.sleep(30)
        return X.sum(axis=1)

    return gc.FunctionProblem(f, ([-1.0] * 2, [1.0] * 2), name="hangs")


def test_an_experiment_stops_a_function_that_hangs_at_its_start_point(tmp_path):
    """Issue 36: the runner evaluated the start point for the record outside the run's time limit."""
    import time

    gc.register_problem("hangs-at-start", _hangs, replace=True)
    try:
        exp = gc.Experiment(
            name="hang", problems=["hangs-at-start"], methods=["de"], seeds=1, budget=100, timeout_s=0.5
        )
        t0 = time.perf_counter()
        gc.run_experiment(exp, tmp_path / "o", quiet=True)
        assert time.perf_counter() - t0 < 10
        (rec,) = gc.report.load_runs(tmp_path / "o").to_dict("records")
        assert "timed out" in rec["error"] and rec["initial_cost"] is None and rec["nfev"] == 0
    finally:
        from globalcoop.catalogue import _PROBLEMS

        _PROBLEMS.remove("hangs-at-start")


def _exits():
    import sys

    def f(X):
        sys.exit(3)

    return gc.FunctionProblem(f, ([-1.0] * 2, [1.0] * 2), name="exits")


def test_a_function_that_calls_sys_exit_is_a_failed_run_and_the_grid_goes_on(tmp_path):
    """Issue 36: sys.exit in a user's function ended the grid half-done, with exit status 0 and no message."""
    gc.register_problem("exits-at-once", _exits, replace=True)
    try:
        exp = gc.Experiment(name="ex", problems=["exits-at-once", "pymoo:ackley"], methods=["de"], seeds=1, budget=60)
        gc.run_experiment(exp, tmp_path / "o", quiet=True)
        recs = {r["scenario"]: r for r in gc.report.load_runs(tmp_path / "o").to_dict("records")}
        assert recs["exits-at-once"]["error"] == "SystemExit: 3" and recs["pymoo:ackley"]["feasible"]
    finally:
        from globalcoop.catalogue import _PROBLEMS

        _PROBLEMS.remove("exits-at-once")


def test_a_records_file_that_is_a_symlink_is_refused_and_its_target_untouched(tmp_path, capsys):
    """Issue 36: records were appended to the target of a runs.jsonl symlink, outside --out."""
    victim = tmp_path / "elsewhere.txt"
    victim.write_text("precious")
    out = tmp_path / "o"
    out.mkdir()
    (out / "runs.jsonl").symlink_to(victim)
    e = tmp_path / "e.toml"
    e.write_text('[experiment]\nname = "e"\nproblems = ["pymoo:ackley"]\nmethods = ["de"]\nseeds = 1\nbudget = 30\n')
    assert main(["run", str(e), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a symbolic link" in err[0] and victim.read_text() == "precious"


def test_coco_logs_follow_the_callers_umask(tmp_path):
    """Issue 36: cocoex makes its folders 0700, so a group folder under umask 002 could not be read by the group."""
    import os

    pytest.importorskip("cocoex")
    old = os.umask(0o002)
    try:
        exp = gc.Experiment(
            name="u", problems=["coco:bbob_f001_i01_d02"], methods=["de"], seeds=1, budget=40, coco_log=True
        )
        gc.run_experiment(exp, tmp_path / "o", quiet=True)
    finally:
        os.umask(old)
    made = [p for p in (tmp_path / "o" / "coco").rglob("*")] + [tmp_path / "o" / "coco"]
    assert made and all((p.stat().st_mode & 0o777) in (0o775, 0o664) for p in made)


def test_a_problem_too_large_for_a_methods_memory_is_one_clear_error():
    """Issue 36: 100,000 variables ended in numpy's MemoryError (CMA-ES asked for a 74.5 GiB covariance)."""
    with pytest.raises(ValueError, match=r"cmaes: not enough memory for 100000 variables \(Unable to allocate"):
        gc.minimize(lambda X: (X**2).sum(axis=1), "cmaes", budget=100, seed=0, bounds=([-1.0] * 100000, [1.0] * 100000))


@pytest.mark.parametrize("kind", ["file", "dangling link"])
def test_a_coco_folder_cocoex_cannot_use_is_one_line_before_anything_runs(tmp_path, capsys, kind):
    """Issue 36: cocoex's fatal error ended the process, and no run was recorded."""
    pytest.importorskip("cocoex")
    out = tmp_path / "o"
    out.mkdir()
    if kind == "file":
        (out / "coco").write_text("not a folder")
    else:
        (out / "coco").symlink_to(tmp_path / "nowhere")
    e = tmp_path / "c.toml"
    e.write_text(
        '[experiment]\nname = "c"\nproblems = ["coco:bbob_f001_i01_d02"]\nmethods = ["de"]\nseeds = 1\n'
        "budget = 40\ncoco_log = true\n"
    )
    assert main(["run", str(e), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "coco" in err[0] and not (out / "runs.jsonl").exists()
