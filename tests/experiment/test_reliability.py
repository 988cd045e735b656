"""Nothing a user types, and nothing a disk holds, crashes the toolkit or loses a run.

One test family per class of failure: archives that never collide, one runner
per directory, records checked against their experiment, checks before any
move, atomic writes, damaged runs files, absurd numbers, bad options and
flags, unreachable schedulers, and the Python API's edge cases.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scenario_files import two_robots

import globalcoop as gc
from globalcoop import report
from globalcoop.cli import main
from globalcoop.experiment import execute, read_runs, scan_runs, store

TINY = """
[experiment]
name = "tiny"
scenarios = ["case1"]
methods = ["sa"]
constraints = ["repair"]
seeds = 3
budget = 40
"""

SCENARIO = two_robots(2, 10.0)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    return code, err


def one_line_exit_2(args, capsys, needle=None):
    code, err = run_cli(args, capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    if needle:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def tiny(tmp_path, capsys):
    exp = write(tmp_path / "tiny.toml", TINY)
    out = tmp_path / "out"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    return exp, out


# ------------------------------------------------------------------ data first
def test_archives_never_collide_and_never_replace(tmp_path, capsys, tiny):
    _, out = tiny
    runs = out / "runs.jsonl"
    first = runs.read_text()
    changed = write(tmp_path / "tiny.toml", TINY.replace("budget = 40", "budget = 41"))
    assert main(["run", str(changed), "--out", str(out), "--force", "--quiet"]) == 0
    second = runs.read_text()
    back = write(tmp_path / "tiny.toml", TINY)
    assert main(["run", str(back), "--out", str(out), "--force", "--quiet"]) == 0  # within the same second
    archives = sorted(p for p in out.iterdir() if p.name.startswith("runs.jsonl."))
    assert len(archives) == 2
    assert {a.read_text() for a in archives} == {first, second}  # nothing lost, nothing replaced
    assert len(read_runs(runs)) == 3
    # a free name is found even when the plain one is taken
    (out / "x.jsonl").write_text("a\n")
    taken = store._archive_name(out / "x.jsonl")
    taken.write_text("keep\n")
    moved = store.set_aside(out / "x.jsonl")
    assert moved != taken and taken.read_text() == "keep\n" and moved.read_text() == "a\n"


def test_a_second_runner_on_the_same_directory_is_refused(tmp_path):
    slow = write(
        tmp_path / "slow.toml",
        TINY.replace('methods = ["sa"]', 'methods = ["slsqp-multistart"]').replace(
            "budget = 40", "budget = 25000"
        ),  # holds the lock for a few seconds
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "globalcoop.cli", "run", str(slow), "--out", str(out), "--quiet"]
    a = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / ".lock").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    b = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    a.wait(timeout=300)
    assert a.returncode == 0, a.stderr.read()
    assert b.returncode == 2 and "another globalcoop run" in b.stderr and str(out) in b.stderr
    assert len(b.stderr.strip().splitlines()) == 1
    recs = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert len(recs) == 3 == len({store.record_key(r) for r in recs})


def test_the_report_counts_a_duplicated_run_once_and_warns(tiny):
    _, out = tiny
    runs = out / "runs.jsonl"
    lines = runs.read_text().splitlines(keepends=True)
    runs.write_text("".join(lines + lines))
    with pytest.warns(UserWarning, match="more than once"):
        df = report.load_runs(out)
    assert len(df) == 3


def test_records_of_another_experiment_are_refused_without_a_manifest(tmp_path, capsys, tiny):
    _, out = tiny
    (out / "experiment.json").unlink()
    changed = write(tmp_path / "tiny.toml", TINY.replace('name = "tiny"', 'name = "huge"'))
    one_line_exit_2(["run", changed, "--out", out], capsys, "do not belong to this experiment")
    assert len(read_runs(out / "runs.jsonl")) == 3  # kept as they were
    assert not (out / "experiment.json").exists()


def test_a_failed_force_moves_nothing(tmp_path, capsys, tiny, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(execute, "SCHEDULER_TIMEOUT", 1.0)
    _, out = tiny
    before = sorted(p.name for p in out.iterdir())
    changed = write(tmp_path / "tiny.toml", TINY.replace("budget = 40", "budget = 80"))
    # the scheduler is checked before anything is moved: nothing listens on this port
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    one_line_exit_2(["run", changed, "--out", out, "--force", "--scheduler", f"tcp://127.0.0.1:{port}"], capsys)
    assert sorted(p.name for p in out.iterdir()) == before
    assert len(read_runs(out / "runs.jsonl")) == 3


@pytest.mark.parametrize("content", ["", "{", "[1, 2]", '{"source": "x"}'])
def test_an_unreadable_manifest_is_named_with_what_to_do(tmp_path, capsys, tiny, content):
    exp, out = tiny
    (out / "experiment.json").write_text(content)
    line = one_line_exit_2(["run", exp, "--out", out], capsys, "experiment.json")
    assert "delete it" in line or "--force" in line
    assert main(["run", str(exp), "--out", str(out), "--force", "--quiet"]) == 0
    assert json.loads((out / "experiment.json").read_text())["name"] == "tiny"


def test_writes_are_atomic_when_the_disk_fills(tmp_path, monkeypatch, tiny):
    from globalcoop import _io

    _, out = tiny
    assert main(["report", str(out)]) == 0
    old = (out / "summary.csv").read_bytes()

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_io.os, "replace", full)
    with pytest.raises(OSError):
        report.write_report(out)
    assert (out / "summary.csv").read_bytes() == old  # the old file, whole
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    assert main(["report", str(out)]) == 2  # and the CLI says so in one line


@pytest.mark.parametrize("garbage", ["{}", "[1, 2]", "null", "{not json", '{"scenario": 3}', "7"])
def test_damaged_lines_warn_never_crash_and_are_kept_aside(tmp_path, capsys, tiny, garbage):
    exp, out = tiny
    runs = out / "runs.jsonl"
    lines = runs.read_text().splitlines(keepends=True)
    runs.write_text(lines[0] + garbage + "\n" + "".join(lines[1:]))
    scan = scan_runs(runs)
    assert len(scan.records) == 3 and [r[0] for r in scan.rejected] == [2]
    with pytest.warns(UserWarning, match=r"runs.jsonl:2"):
        assert len(read_runs(runs)) == 3
    assert main(["report", str(out)]) == 0
    assert "3 runs" in (out / "report.md").read_text()
    assert main(["validate", str(out), "--trials", "20"]) == 0
    # a resume keeps every record and moves the damaged line aside, never leaving it in place
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    assert len(read_runs(runs)) == 3 and not scan_runs(runs).rejected
    assert (out / "runs.jsonl.rejected").read_text() == garbage + "\n"
    capsys.readouterr()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_terminated_or_killed_runner_leaves_no_workers(tmp_path, sig):
    exp = write(
        tmp_path / "par.toml",
        TINY.replace('methods = ["sa"]', 'methods = ["slsqp-multistart"]')
        .replace("budget = 40", "budget = 20000")
        .replace("seeds = 3", "seeds = 6\nn_jobs = 2"),
    )
    out = tmp_path / "out"
    marker = f"gc-test-{os.getpid()}-{time.time_ns()}"
    env = dict(os.environ, GLOBALCOOP_TEST_MARKER=marker)
    p = subprocess.Popen(
        [sys.executable, "-m", "globalcoop.cli", "run", str(exp), "--out", str(out), "--quiet"],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )

    def marked() -> list[int]:
        pids = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit() and int(d.name) != p.pid:
                try:
                    if marker.encode() in (d / "environ").read_bytes():
                        pids.append(int(d.name))
                except OSError:
                    continue
        return pids

    deadline = time.time() + 60
    while len(marked()) < 4 and time.time() < deadline:  # two resource trackers and two loky workers are up
        time.sleep(0.1)
    assert len(marked()) >= 4, "no worker started"
    time.sleep(2.0)  # the workers have their first runs
    p.send_signal(sig)
    p.wait(timeout=30)
    assert p.returncode == (130 if sig == signal.SIGTERM else -signal.SIGKILL)
    # SIGTERM: the pool is shut down; SIGKILL: a busy worker's watchdog sees it is orphaned within a second,
    # an idle one exits after loky's idle timeout (experiment.LOKY_IDLE_TIMEOUT, 10 s)
    deadline = time.time() + 20
    while marked() and time.time() < deadline:
        time.sleep(0.2)
    assert not marked(), "loky workers outlived the runner"
    if sig == signal.SIGTERM:  # the line says how to go on (issue 35)
        err = p.stderr.read()
        assert "interrupted; recorded runs are kept;" in err and f"globalcoop run {exp} --out {out}" in err


def _marked(marker: str, skip: int) -> list[int]:
    """The processes whose environment carries ``marker``, but ``skip``."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != skip:
            try:
                if marker.encode() in (d / "environ").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_terminated_or_killed_minimize_leaves_no_workers(tmp_path, sig):
    """Issue 36, class 5: ``globalcoop minimize --n-jobs 2``'s loky workers die with it."""
    marker = f"gc-test-{os.getpid()}-{time.time_ns()}"
    env = dict(os.environ, GLOBALCOOP_TEST_MARKER=marker)
    p = subprocess.Popen(
        [sys.executable, "-m", "globalcoop.cli", "minimize", "case1", "de", "--budget", "100000000", "--n-jobs", "2"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 90
    while len(_marked(marker, p.pid)) < 3 and time.time() < deadline:  # a resource tracker and two workers
        time.sleep(0.1)
    assert len(_marked(marker, p.pid)) >= 3, "no worker started"
    time.sleep(1.0)
    p.send_signal(sig)
    p.wait(timeout=30)
    deadline = time.time() + 8  # well inside loky's idle timeout: the watchdog, not the timeout, ends them
    while _marked(marker, p.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _marked(marker, p.pid), "loky workers outlived minimize"


def test_a_runner_that_finds_a_fresh_directory_locked_leaves_it_to_its_owner(tmp_path, monkeypatch):
    """Issue 36, class 5: two runners on one fresh --out; the one refused must not remove the owner's directory."""
    exp = write(tmp_path / "e.toml", TINY)
    out = tmp_path / "out"

    class Taken:  # the other runner made the lock between this one's mkdir and its lock
        def __init__(self, directory):
            self.directory = directory

        def __enter__(self):
            (self.directory / "runs.jsonl").write_text('{"owner": "the other runner"}\n')
            raise gc.GlobalcoopError(f"{self.directory}: another globalcoop run is writing into this directory")

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(execute, "DirectoryLock", Taken)
    with pytest.raises(gc.GlobalcoopError, match="another globalcoop run"):
        gc.run_experiment(gc.load_experiment(exp), out, quiet=True)
    assert (out / "runs.jsonl").read_text() == '{"owner": "the other runner"}\n'


@pytest.mark.parametrize("where", ["after the set-aside file", "before the set-aside file"])
def test_a_set_aside_killed_half_way_is_finished_once_no_record_in_two_files(tmp_path, monkeypatch, where):
    """Issue 36, class 5: a kill while changed cells are set aside leaves each old record in exactly one file."""
    exp = write(tmp_path / "e.toml", TINY)
    out = tmp_path / "out"
    gc.run_experiment(gc.load_experiment(exp), out, quiet=True)
    old = (out / "runs.jsonl").read_text().splitlines()
    grown = write(tmp_path / "e.toml", TINY.replace("budget = 40", "budget = 41"))
    real_write = store.atomic_write

    def killed(path, data):
        if Path(path).name == "runs.jsonl":  # the set-aside file is written; the runs file is not rewritten
            raise KeyboardInterrupt
        return real_write(path, data)

    if where == "after the set-aside file":
        monkeypatch.setattr(store, "atomic_write", killed)
    else:
        real_open = open

        def no_file(file, mode="r", *a, **k):
            if "x" in mode and ".changed-" in str(file):
                raise KeyboardInterrupt
            return real_open(file, mode, *a, **k)

        monkeypatch.setattr("builtins.open", no_file)
    with pytest.raises(KeyboardInterrupt):
        gc.run_experiment(gc.load_experiment(grown), out, quiet=True)
    monkeypatch.undo()
    assert (out / "runs.jsonl.moving").exists()
    gc.run_experiment(gc.load_experiment(grown), out, quiet=True)
    aside = sorted(out.glob("runs.jsonl.changed-*"))
    held = [ln for f in aside for ln in f.read_text().splitlines()]
    assert sorted(held) == sorted(old)  # every old record once, in one file: none lost, none twice
    assert len(aside) == 1 and not (out / "runs.jsonl.moving").exists()
    now = read_runs(out / "runs.jsonl")
    assert len(now) == len(old) and all(r["budget"] == 41 for r in now)


def test_a_whole_file_set_aside_killed_between_link_and_unlink_is_finished(tmp_path):
    runs = tmp_path / "runs.jsonl"
    runs.write_text('{"a": 1}\n{"a": 2}\n')
    real_unlink = Path.unlink
    dst = None

    def killed(self, *a, **k):
        if self == runs:
            raise KeyboardInterrupt
        return real_unlink(self, *a, **k)

    Path.unlink = killed
    try:
        with pytest.raises(KeyboardInterrupt):
            store.set_aside(runs)
    finally:
        Path.unlink = real_unlink
    (dst,) = [p for p in tmp_path.glob("runs.jsonl.2*")]
    assert os.path.samefile(runs, dst)
    assert store.finish_interrupted_move(runs) == 2
    assert not runs.exists() and dst.read_text() == '{"a": 1}\n{"a": 2}\n'
    assert not (tmp_path / "runs.jsonl.moving").exists()


# ------------------------------------------------------ one clear line, exit 2
ABSURD = [
    ("segment_duration = 10.0", "segment_duration = 1e308", "segment_duration"),
    ("segments = 2", "segments = 100000000000000000000", "segments"),
    ("segments = 2", "segments = 10000000", "segments"),
    ("dt = 0.1", "dt = 1e-300", "segment_duration"),
    ("sigma_v = 0.025", "sigma_v = 1e308", "sigma_v"),
    ("sigma_range = 0.05", "sigma_range = 1e-300", "sigma_range"),
    ("p0_std = [0.1, 0.1, 0.0174]", "p0_std = [1e-300, 1e-300, 1e-300]", "p0_std"),
    ("sigma_range = 0.05", "sigma_range = 1e-6", "sigma_range"),  # finite, but not computed faithfully
    ("goal = [0.0, 5.0]", "goal = [0.0, 1000.0]", "robots"),
]


@pytest.mark.parametrize(("old", "new", "field"), ABSURD)
def test_absurd_but_finite_numbers_are_refused_at_load_time(tmp_path, capsys, old, new, field):
    assert old in SCENARIO
    f = write(tmp_path / "s.toml", SCENARIO.replace(old, new, 1))
    with pytest.raises(gc.ScenarioError, match=field) as exc:
        gc.load_scenario(f)
    assert str(f) in str(exc.value)
    one_line_exit_2(["demo", f], capsys, field)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    field=st.sampled_from(["dt", "sigma_v", "sigma_w", "sigma_range", "v_max", "r_min", "rho_min", "segment_duration"]),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(min_value=-(10**30), max_value=10**30),
        st.sampled_from(["x", "true", "[]"]),
    ),
)
def test_any_number_in_any_field_loads_or_gives_a_scenario_error(tmp_path, field, value):
    toml = str(value).replace("inf", "inf") if isinstance(value, float) and not math.isfinite(value) else None
    toml = toml or json.dumps(value)
    text = "\n".join(f"{field} = {toml}" if line.startswith(f"{field} =") else line for line in SCENARIO.splitlines())
    f = write(tmp_path / "h.toml", text)
    # the numbers are checked by load_scenario; whether they give a finite cost, by the evaluator that computes it
    try:
        sc = gc.load_scenario(f)
        ev = gc.CostEvaluator(sc)
    except gc.ScenarioError as exc:
        assert str(f) in str(exc)
        return
    assert np.isfinite(ev.cost(sc.initial_guess("straight")))


def test_deeply_nested_toml_is_one_line(tmp_path, capsys):
    f = write(tmp_path / "deep.toml", "x = " + "[" * 5000 + "]" * 5000 + "\n")
    one_line_exit_2(["demo", f], capsys, "nested too deeply")
    one_line_exit_2(["run", f, "--out", tmp_path / "o"], capsys, "nested too deeply")
    assert not (tmp_path / "o").exists()


BAD_EXPERIMENTS = [
    ('methods = ["sa"]', '[experiment.methods.de]\nvariant = "bogus"', "variant"),
    ('methods = ["sa"]', '[experiment.methods.de]\ninit_size = "five"', "init_size"),
    ('methods = ["sa"]', "[experiment.methods.de]\ninit_size = -3", "init_size"),
    ('methods = ["sa"]', '[experiment.methods.de-best1bin]\nstrategy = "bogus"', "strategy"),
    ('methods = ["sa"]', '[experiment.methods.slsqp]\nftol = "tiny"', "ftol"),
    ('methods = ["sa"]', '[experiment.methods.ga-sbx]\neta_crossover = "x"', "eta_crossover"),
    ('methods = ["sa"]', "[experiment.methods.ga]\npop_size = 2", "pop_size"),
    ('methods = ["sa"]', "[experiment.methods.sa]\nchains = true", "chains"),
    ('methods = ["sa"]', "[experiment.methods.cmaes]\nsigma0 = 0.0", "sigma0"),
    ("seeds = 3", "seeds = [-1]", "seeds"),
    ("seeds = 3", "seeds = 1000000000000", "seeds"),
    ("budget = 40", "budget = 1e9", "budget"),
    ("budget = 40", 'budget = 40\nscheduler = "not a url"', "scheduler"),
    ("budget = 40", "budget = 40\nineq_tol = -1.0", "ineq_tol"),
]


@pytest.mark.parametrize(("old", "new", "field"), BAD_EXPERIMENTS)
def test_bad_experiment_fields_are_refused_before_anything_runs(tmp_path, capsys, old, new, field):
    text = TINY.replace(old, new, 1) if not new.startswith("[experiment.methods") else TINY + new + "\n"
    if new.startswith("[experiment.methods"):
        text = text.replace('methods = ["sa"]\n', "")
    f = write(tmp_path / "bad.toml", text)
    line = one_line_exit_2(["run", f, "--out", tmp_path / "o"], capsys, field)
    assert str(f) in line
    assert not (tmp_path / "o").exists()


def test_a_scheduler_that_is_not_dask_times_out(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(execute, "SCHEDULER_TIMEOUT", 1.0)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []
    stop = threading.Event()

    def accept():  # accepts, answers nothing: like an HTTP server waiting for a request
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    f = write(tmp_path / "t.toml", TINY)
    t0 = time.time()
    try:
        one_line_exit_2(
            ["run", f, "--out", tmp_path / "o", "--scheduler", f"tcp://127.0.0.1:{srv.getsockname()[1]}"],
            capsys,
            "unreachable",
        )
    finally:
        stop.set()
        t.join()
        for c in conns:
            c.close()
        srv.close()
    assert time.time() - t0 < 30
    assert not (tmp_path / "o").exists()


def test_flags_and_small_things(tmp_path, capsys, tiny):
    exp, out = tiny
    one_line_exit_2(["run", exp, "--out", ""], capsys, "--out")
    one_line_exit_2(["run", exp, "--out", out, "--scheduler", "not a url"], capsys, "--scheduler")
    one_line_exit_2(["run", exp, "--out", out, "--n-jobs", "0"], capsys, "--n-jobs")
    one_line_exit_2(["report", out, "--baseline", "nosuch"], capsys, "--baseline")
    one_line_exit_2(["validate", out, "--trials", "2"], capsys, "trials")
    one_line_exit_2(["validate", out, "--seed", "-1"], capsys, "--seed")
    one_line_exit_2(["report", tmp_path / "nowhere"], capsys, "runs")
    assert not (tmp_path / "nowhere").exists()


def test_a_directory_whose_only_run_failed_is_reported(tmp_path):
    rec = {
        "experiment": "x",
        "scenario": "case1",
        "guess": "straight",
        "method": "slsqp",
        "constraints": "repair",
        "seed": 1,
        "fun": None,
        "feasible": False,
        "nfev": 0,
        "njev": 0,
        "wall_time": 0.0,
        "x": None,
        "history": [],
        "error": "Boom: x",
        "options": {},
        "versions": {},
        "initial_cost": -54.1,
    }
    (tmp_path / "runs.jsonl").write_text(json.dumps(rec) + "\n")
    assert main(["report", str(tmp_path)]) == 0
    assert "No method has a strictly feasible median" in (tmp_path / "report.md").read_text()


# ------------------------------------------------------------------ Python API
def test_empty_batches_give_empty_answers():
    sc = gc.get_scenario("case1")
    ev = gc.CostEvaluator(sc)
    empty = np.zeros((0, sc.dim))
    assert ev.cost_batch(empty).shape == (0,)
    assert ev.violations_batch(empty).shape == (0, 4) == ev.worst_violations_batch(empty).shape
    pr = gc.TrajectoryProblem(sc)
    ev = pr.evaluate(np.zeros((0, pr.n_var)))
    assert ev.objective.shape == ev.violation.shape == (0,) and pr.nfev == 0


def test_minimize_refuses_bad_starts_and_seeds_and_never_calls_nan_a_success():
    box = ([-1.0] * 3, [1.0] * 3)
    with pytest.raises(ValueError, match="x0"):
        gc.minimize(lambda X: X.sum(1), "cmaes", budget=10, seed=0, bounds=box, x0=np.full(3, np.nan))
    for seed in ("abc", -1, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            gc.minimize(lambda X: X.sum(1), "cmaes", budget=10, seed=seed, bounds=box)
    for value in (np.nan, -np.inf):
        r = gc.minimize(lambda X, v=value: np.full(len(X), v), "cmaes", budget=50, seed=0, bounds=box)
        assert not r.success and not r.feasible


def test_make_formation_gives_up_with_a_clear_error():
    t0 = time.time()
    with pytest.raises(ValueError, match="rho_min"):
        gc.make_formation(3, 2, "random", seed=0, rho_min=100.0)
    assert time.time() - t0 < 10
