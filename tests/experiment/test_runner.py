"""The experiment runner: grid, records, resume after a kill, refusal, bad input, backends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from globalcoop.cli import main
from globalcoop.experiment import execute, load_experiment, read_runs, run_experiment

SMALL = """
[experiment]
name = "small"
scenarios = ["case1", "case2"]
methods = ["cmaes", "de"]
constraints = ["repair", "penalty"]
seeds = 2
budget = 300
n_jobs = 1

[experiment.guesses]
case2 = ["straight", "drive-then-range"]
"""

KEYS = ("scenario", "guess", "method", "constraints", "seed")


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def keys(records):
    return [tuple(r[k] for k in KEYS) for r in records]


def comparable(records):
    return {tuple(r[k] for k in KEYS): (r["fun"], r["x"], r["history"], r["nfev"], r["feasible"]) for r in records}


def test_grid_size_and_record_fields(tmp_path):
    exp = load_experiment(write(tmp_path, SMALL))
    assert len(exp.grid()) == (1 + 2) * 2 * 2 * 2  # (case1 x straight + case2 x 2 guesses) x methods x modes x seeds
    assert len(set(exp.seeds)) == 2
    stats = run_experiment(exp, tmp_path / "out", quiet=True)
    assert stats == {"total": 24, "done_before": 0, "ran": 24}
    recs = read_runs(tmp_path / "out" / "runs.jsonl")
    assert sorted(keys(recs)) == sorted(s.key for s in exp.grid())
    r = recs[0]
    for k in (
        "scenario",
        "method",
        "constraints",
        "seed",
        "fun",
        "feasible",
        "nfev",
        "njev",
        "wall_time",
        "x",
        "history",
        "error",
        "options",
        "versions",
        "initial_cost",
    ):
        assert k in r
    assert r["versions"]["numpy"] and r["nfev"] <= 300


def test_resume_skips_recorded_runs_and_redoes_a_partial_line(tmp_path):
    exp = load_experiment(write(tmp_path, SMALL))
    out = tmp_path / "out"
    run_experiment(exp, out, quiet=True)
    runs = out / "runs.jsonl"
    lines = runs.read_text().splitlines(keepends=True)
    # as if killed mid-write: the last record is half a line
    runs.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])
    stats = run_experiment(exp, out, quiet=True)
    assert stats["ran"] == 1 and stats["done_before"] == 23
    recs = read_runs(runs)
    assert len(recs) == 24 and len(set(keys(recs))) == 24
    assert run_experiment(exp, out, quiet=True)["ran"] == 0


def test_resume_after_sigkill_runs_everything_exactly_once(tmp_path):
    exp_path = write(tmp_path, SMALL.replace("budget = 300", "budget = 1500"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "globalcoop.cli", "run", str(exp_path), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if runs.exists() and runs.read_text().count("\n") >= 3:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = len(read_runs(runs))
    assert 3 <= before < 24
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    recs = read_runs(runs)
    assert sorted(keys(recs)) == sorted(s.key for s in load_experiment(exp_path).grid())


def test_a_changed_experiment_reruns_its_changed_cells_and_another_is_refused_unless_forced(tmp_path, capsys):
    p = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    first = (out / "runs.jsonl").read_text()
    p.write_text(SMALL.replace("budget = 300", "budget = 301"))  # every cell changes: set aside, run again
    capsys.readouterr()
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    assert "24 recorded run(s) whose cell changed or left the experiment set aside" in capsys.readouterr().err
    kept = [f for f in out.iterdir() if f.name.startswith("runs.jsonl.changed-")]
    assert len(kept) == 1 and kept[0].read_text() == first  # nothing recorded is lost
    assert all(r["budget"] == 301 for r in read_runs(out / "runs.jsonl"))
    second = (out / "runs.jsonl").read_text()
    # another experiment (another name) is refused, unless forced
    p.write_text(SMALL.replace('name = "small"', 'name = "other"'))
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and len(err.strip().splitlines()) == 1
    assert (out / "runs.jsonl").read_text() == second
    # the execution settings are not part of the experiment's identity
    p.write_text(SMALL.replace("budget = 300", "budget = 301").replace("n_jobs = 1", "n_jobs = 2"))
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    assert (out / "runs.jsonl").read_text() == second
    p.write_text(SMALL.replace('name = "small"', 'name = "other"'))
    assert main(["run", str(p), "--out", str(out), "--quiet", "--force"]) == 0
    kept = [f for f in out.iterdir() if f.name.startswith("runs.jsonl.") and "changed" not in f.name]
    assert len(kept) == 1 and kept[0].read_text() == second
    assert all(r["experiment"] == "other" for r in read_runs(out / "runs.jsonl"))


BAD = [
    (SMALL.replace('"cmaes", "de"', '"cmaes", "nelder"'), "nelder"),
    (SMALL.replace('"case1", "case2"', '"case1", "case9"'), "case9"),
    (SMALL.replace("budget = 300", "budget = 0"), "budget"),
    (SMALL.replace("budget = 300", "budget = -5"), "budget"),
    (SMALL.replace("seeds = 2\n", ""), "seeds"),
    (SMALL.replace('constraints = ["repair", "penalty"]', 'constraints = ["soft"]'), "constraints"),
    (SMALL.replace("[experiment]", "[experiment\n"), "malformed TOML"),
    (SMALL.replace('methods = ["cmaes", "de"]', "methods = []"), "methods"),
    (SMALL + "\n[experiment.methods]\n", "methods"),
    (SMALL.replace('"case1", "case2"', '"case1", "broken.toml"'), "broken.toml"),
    (SMALL.replace("n_jobs = 1", 'n_jobs = 1\nbackend = "dask"\nscheduler = "tcp://127.0.0.1:9"'), "unreachable"),
    (SMALL.replace('case2 = ["straight", "drive-then-range"]', 'case1 = ["triangle-detour"]'), "triangle-detour"),
    (SMALL.replace("seeds = 2", "sedes = 2"), "sedes"),
]


@pytest.mark.parametrize(("text", "needle"), BAD, ids=[b[1] for b in BAD])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, text, needle):
    (tmp_path / "broken.toml").write_text("dt = 0.1\nsegments = 4\n")
    p = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err
    assert str(p) in err or needle == "unreachable"
    assert not out.exists()


def test_missing_experiment_file_and_console_script(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "globalcoop.cli", "run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "no such experiment file" in r.stderr and "Traceback" not in r.stderr


def test_a_method_that_raises_is_recorded_and_the_batch_goes_on(tmp_path, monkeypatch):
    real = execute.minimize

    def flaky(prob, method, **kw):
        if method == "de":
            raise RuntimeError("library exploded")
        return real(prob, method, **kw)

    monkeypatch.setattr(execute, "minimize", flaky)
    exp = load_experiment(write(tmp_path, SMALL))
    run_experiment(exp, tmp_path / "out", quiet=True)
    recs = read_runs(tmp_path / "out" / "runs.jsonl")
    assert len(recs) == 24
    de = [r for r in recs if r["method"] == "de"]
    assert all(r["error"] == "RuntimeError: library exploded" and r["fun"] is None for r in de)
    assert all(r["error"] is None and r["feasible"] for r in recs if r["method"] == "cmaes")


def test_records_equal_across_n_jobs_and_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    exp = load_experiment(write(tmp_path, SMALL))
    run_experiment(exp, tmp_path / "one", quiet=True, n_jobs=1)
    run_experiment(exp, tmp_path / "two", quiet=True, n_jobs=2)
    one = comparable(read_runs(tmp_path / "one" / "runs.jsonl"))
    assert one == comparable(read_runs(tmp_path / "two" / "runs.jsonl"))
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert (
            main(
                [
                    "run",
                    str(tmp_path / "exp.toml"),
                    "--out",
                    str(tmp_path / "dask"),
                    "--quiet",
                    "--scheduler",
                    cluster.scheduler_address,
                ]
            )
            == 0
        )
    assert one == comparable(read_runs(tmp_path / "dask" / "runs.jsonl"))


def test_a_libraries_warnings_go_to_its_runs_record_not_the_terminal(tmp_path, monkeypatch, capsys):
    import warnings

    real = execute.minimize

    def noisy(prob, method, **kw):
        if method == "de":
            for i in range(3):
                warnings.warn(f"overflow in exp\narray([{i}])", RuntimeWarning, stacklevel=2)
            warnings.warn("deprecated thing", DeprecationWarning, stacklevel=2)
        return real(prob, method, **kw)

    monkeypatch.setattr(execute, "minimize", noisy)
    exp = load_experiment(write(tmp_path, SMALL.replace("seeds = 2", "seeds = 1")))
    run_experiment(exp, tmp_path / "out", quiet=True)
    assert "overflow" not in capsys.readouterr().err
    for r in read_runs(tmp_path / "out" / "runs.jsonl"):
        if r["method"] == "de":  # every run records all of its own, whatever ran before it in the process
            assert r["warnings"] == [
                {"category": "RuntimeWarning", "message": "overflow in exp", "count": 3},
                {"category": "DeprecationWarning", "message": "deprecated thing", "count": 1},
            ]
        else:
            assert "warnings" not in r and r["error"] is None, (r["method"], r.get("warnings"))


def test_a_seed_subset_is_the_start_of_the_full_grid(tmp_path, capsys):
    exp = write(tmp_path, SMALL)
    assert main(["run", str(exp), "--out", str(tmp_path / "part"), "--quiet", "--seeds", "1"]) == 0
    assert "12 in the grid (its first 1 of 2 seeds; the full grid has 24)" in capsys.readouterr().out
    part = read_runs(tmp_path / "part" / "runs.jsonl")
    assert len(part) == 12 and len({r["seed"] for r in part}) == 1
    # resuming without the limit completes the grid; the records are the full run's
    assert main(["run", str(exp), "--out", str(tmp_path / "part"), "--quiet"]) == 0
    assert "12 run(s) done now, 12 already recorded, 24 in the grid" in capsys.readouterr().out
    run_experiment(load_experiment(exp), tmp_path / "full", quiet=True)
    assert comparable(read_runs(tmp_path / "part" / "runs.jsonl")) == comparable(
        read_runs(tmp_path / "full" / "runs.jsonl")
    )
    assert main(["run", str(exp), "--out", str(tmp_path / "x"), "--seeds", "0"]) == 2


def test_records_equal_on_a_real_dask_cluster(tmp_path):
    # what the README documents: a `dask scheduler` and two `dask worker` processes, here all on localhost
    distributed = pytest.importorskip("distributed")
    exp = load_experiment(write(tmp_path, SMALL))
    run_experiment(exp, tmp_path / "one", quiet=True, n_jobs=1)
    sched_file = tmp_path / "scheduler.json"
    env = os.environ | {"PYTHONWARNINGS": "ignore"}
    cli = [sys.executable, "-m"]
    procs = [
        subprocess.Popen(
            [
                *cli,
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        *cli,
                        "distributed.cli.dask_worker",
                        address,
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                )
            )
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        assert (
            main(
                ["run", str(tmp_path / "exp.toml"), "--out", str(tmp_path / "dask"), "--quiet", "--scheduler", address]
            )
            == 0
        )
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    assert comparable(read_runs(tmp_path / "one" / "runs.jsonl")) == comparable(
        read_runs(tmp_path / "dask" / "runs.jsonl")
    )


def test_experiments_run_script(tmp_path):
    p = write(tmp_path, SMALL.replace("seeds = 2", "seeds = [7]").replace('"cmaes", "de"', '"de"'))
    script = Path(__file__).parents[2] / "experiments" / "run.py"
    r = subprocess.run(
        [sys.executable, str(script), str(p), "--out", str(tmp_path / "o"), "--quiet"], capture_output=True
    )
    assert r.returncode == 0
    recs = read_runs(tmp_path / "o" / "runs.jsonl")
    assert len(recs) == 6 and {r["seed"] for r in recs} == {7}
    assert json.loads((tmp_path / "o" / "experiment.json").read_text())["name"] == "small"


GROW = """
[experiment]
name = "grow"
scenarios = ["case1"]
methods = ["sa", "de"]
constraints = ["repair", "penalty"]
seeds = 2
budget = 2000
"""


def test_a_grown_experiment_runs_only_its_new_and_changed_cells_even_when_killed(tmp_path, capsys):
    """Seeds 2 -> 3, a method added, one method's option changed: the unchanged cells stay bit for bit, the
    changed ones are set aside and rerun, and a SIGKILL in the middle of the grown run loses nothing."""
    p = write(tmp_path, GROW)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    first = {tuple(r[k] for k in KEYS): r for r in read_runs(out / "runs.jsonl")}
    assert len(first) == 8
    grown = GROW.replace("seeds = 2", "seeds = 3").replace('methods = ["sa", "de"]', 'methods = ["sa", "de", "cmaes"]')
    grown += "\n[experiment.methods.sa]\nchains = 8\n[experiment.methods.de]\n[experiment.methods.cmaes]\n"
    grown = grown.replace('methods = ["sa", "de", "cmaes"]\n', "")
    p.write_text(grown)
    exp = load_experiment(p)
    assert len(exp.grid()) == 18 and exp.methods["sa"] == {"chains": 8}
    # the grown run, killed once it has written a few of its runs
    cmd = [sys.executable, "-m", "globalcoop.cli", "run", str(p), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    runs = out / "runs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the 4 unchanged de cells are kept; wait for 3 new runs after them
        if runs.exists() and runs.read_text().count("\n") >= 7:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 7 <= len(read_runs(runs)) < 18  # killed in the middle
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    recs = read_runs(runs)
    assert sorted(keys(recs)) == sorted(s.key for s in exp.grid())  # every cell once
    now = {tuple(r[k] for k in KEYS): r for r in recs}
    for key, old in first.items():
        if key[2] == "de":  # unchanged: the very record, bit for bit
            assert now[key] == old
        else:  # sa's option changed: run again with chains = 8
            assert now[key]["options"] == {"chains": 8} and now[key]["nfev"] <= 2000
    changed = [f for f in out.iterdir() if f.name.startswith("runs.jsonl.changed-")]
    aside = [json.loads(line) for f in changed for line in f.read_text().splitlines()]
    assert sorted(tuple(r[k] for k in KEYS) for r in aside) == sorted(k for k in first if k[2] == "sa")
    # and nothing more to do
    assert run_experiment(load_experiment(p), out, quiet=True)["ran"] == 0
