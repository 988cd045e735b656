"""The committed experiments reproduce bit for bit from their files: fingerprints, and a sample of cells.

The oracle is the committed record itself (``results/<name>/runs.jsonl``),
written by an earlier version of the code: a refactoring that changed a bit
of any result, or an experiment's identity, fails here.

The sample holds cheap cells of the methods whose own work is elementwise
(SA, DE, the GA, pygmo's PSO). Methods that call LAPACK or BLAS (CMA-ES's
eigendecomposition, SLSQP's least squares) run kernels that OpenBLAS picks by
CPU (AVX-512 or AVX2), which round differently; on another CPU their runs
agree to about 1e-11 at first and then part ways, so their records reproduce
only on the CPU that made them.

Elementwise work is not CPU-proof either: numpy's float64 ``power``, ``exp``,
``log`` and the trigonometric ufuncs have AVX-512 code of their own, which
rounds some arguments one ulp away from the AVX2 path, and ``np.dot`` (in
numpy and in the compiled kernels) is OpenBLAS, whose kernels are chosen by
CPU model, not by instruction set. The committed records were made where
numpy runs its AVX-512 code and OpenBLAS its SkylakeX kernels (x86-64-v4),
and every cell below reproduces there. Elsewhere two did not: on an AVX2-only
AMD EPYC (2026-12-22) ``de-lshade`` and ``ga`` on case2 part from their
records at the 14th digit of one cost after 2,928 evaluations; on an AMD EPYC
with AVX-512 for which OpenBLAS 0.3.30/0.3.31 picks its Haswell kernels
(2026-12-24) ``ga`` reproduces and ``de-lshade`` ends 0.014 nats away, and
with ``OPENBLAS_CORETYPE=SkylakeX`` both reproduce. So the cells split by
what they need: :data:`PORTABLE` runs everywhere; :data:`NUMPY_AVX512` where
numpy has AVX-512; :data:`BLAS_AVX512` where OpenBLAS also runs AVX-512
kernels, in a child process with ``OPENBLAS_CORETYPE=SkylakeX`` where the
CPU has AVX-512 and OpenBLAS chose otherwise; anything else is skipped with
the reason.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from globalcoop.experiment import RunSpec, load_experiment, run_one

ROOT = Path(__file__).resolve().parents[2]

#: (experiment, scenario, guess, method, constraints, seed index): cheap cells covering each method family
CELLS = [
    ("paper", "case2", "drive-then-range", "sa-metropolis", "penalty", 1),
    ("paper", "case1", "straight", "sa-metropolis", "repair", 4),
    ("paper", "case1", "straight", "de-best1bin", "penalty", 2),
    ("paper", "case2", "straight", "de-best1bin", "repair", 7),
    ("paper", "case1", "straight", "ga-sbx", "penalty", 0),
    ("paper", "case2", "straight", "de-lshade", "repair", 3),
    ("paper", "case1", "straight", "ga-g3pcx", "repair", 6),
    ("paper", "case2", "straight", "ga", "repair", 2),
    ("paper", "case1", "straight", "de", "penalty", 5),
    ("paper", "case2", "straight", "pygmo:pso", "repair", 5),
    ("heldout", "line-test-0", "straight", "pygmo:pso", "repair", 2),
    ("heldout", "rendezvous-test-1", "straight", "pygmo:pso", "repair", 0),
]


#: cells that reproduce only where numpy runs its AVX-512 ufuncs, as on the records' machines
NUMPY_AVX512 = {("paper", "case2", "straight", "ga", "repair", 2)}
#: cells that also need OpenBLAS's AVX-512 (SkylakeX) kernels, as on the records' machines
BLAS_AVX512 = {("paper", "case2", "straight", "de-lshade", "repair", 3)}
#: cells seen to reproduce bit for bit on x86-64-v4 (the records' machines) and on x86-64-v3
PORTABLE = set(CELLS) - NUMPY_AVX512 - BLAS_AVX512
#: OpenBLAS's names of its AVX-512 kernels (``openblas_get_corename``, read by threadpoolctl)
AVX512_CORES = {"skylakex", "cooperlake", "sapphirerapids"}


def _avx512() -> bool:
    """Whether numpy dispatches to its AVX-512 code here, as on the machines that made the records."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__
    except ImportError:  # a numpy without the table: unknown, treated as not
        return False
    return bool(__cpu_features__.get("AVX512_SKX"))


def _blas_avx512() -> bool:
    """Whether every OpenBLAS loaded here (numpy's and scipy's) runs its AVX-512 kernels."""
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, which the compiled kernels' np.dot calls)
    from threadpoolctl import threadpool_info

    blas = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    return bool(blas) and all(str(i.get("architecture", "")).lower() in AVX512_CORES for i in blas)


def _records(name: str) -> list[dict]:
    with open(ROOT / "results" / name / "runs.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


#: the methods issue 33 added to the committed grids (the strong defaults, and former ones a grid had not run);
#: ga-g3pcx and de-lshade hold its first ga and de records, renamed when those defaults moved on
ADDED = {
    "paper": {
        "cmaes",
        "ga",
        "de",
        "sa",
        "cmaes-single",
        "de-rand1bin",
        "ga-g3pcx",
        "de-lshade",
        "auto",
        "auto-dim",
        "auto-sep",
        "coordinate",
        "cmaes-cube",
    },
    "heldout": {"cmaes", "ga", "de", "sa", "de-best1bin", "ga-sbx", "sa-metropolis", "ga-g3pcx", "de-lshade", "auto"},
}
#: the methods whose cells the last growth ran (the newest fingerprint): issue 34's auto; in the paper grid since,
#: auto-dim (the first auto, now probing for separability on unconstrained problems only) and coordinate, then
#: auto-sep (the second auto, before its basin probe), then cmaes-cube (the BIPOP cmaes on the unit cube, when
#: cmaes moved to the box)
NEWEST = {"auto"}
GROWN_PAPER = {"cmaes-cube"}
NEWEST_PAPER = {"auto-sep"}
PREVIOUS_PAPER = {"auto-dim", "coordinate"}
#: the growth before it: issue 33's new ga and de
BEFORE = {"ga", "de"}


#: records made again under a new default, the methods and where their former records are set aside: ga's when its
#: population became 150, cmaes's and cmaes+slsqp's (which runs it) when CMA-ES moved from the unit cube to the box,
#: sa's when its chains became 8
REMAKES = (
    (frozenset({"ga"}), "pop150-"),
    (frozenset({"cmaes", "cmaes+slsqp"}), "box-"),
    (frozenset({"sa"}), "chains8-"),
)


def _remade(name: str, records: list[dict], fingerprint: str, kinds: set[str] | None = None) -> list[dict]:
    """``records`` with the remade ones (:data:`REMAKES`, or those of ``kinds``) as they were before.

    A remake's records carry ``fingerprint`` (the experiment's newest when it was made), and its former ones,
    set aside in ``runs.jsonl.<kind>*``, are of the same cells. ga's first remake, set aside in
    ``runs.jsonl.contended-*`` for its wall times (reports ran beside it), has the same results to the bit.
    """
    key = lambda r: (r["method"], r["scenario"], r["guess"], r["constraints"], r["seed"])  # noqa: E731
    folder = ROOT / "results" / name
    for methods, kind in REMAKES:
        if kinds is not None and kind not in kinds:
            continue
        now = [r for r in records if r["method"] in methods]
        assert now and {r["fingerprint"] for r in now} == {fingerprint}
        (former,) = folder.glob(f"runs.jsonl.{kind}*")
        former = [json.loads(line) for line in former.read_text().splitlines()]
        assert sorted(map(key, former)) == sorted(map(key, now)) and {r["method"] for r in former} == methods
        if kind == "pop150-":
            (contended,) = folder.glob("runs.jsonl.contended-*")
            contended = [json.loads(line) for line in contended.read_text().splitlines()]
            assert {key(r): (r["fun"], r["x"]) for r in contended} == {key(r): (r["fun"], r["x"]) for r in now}
        records = [r for r in records if r["method"] not in methods] + former
    return records


def test_the_paper_experiment_is_the_committed_one():
    """Grown by issue 33 (the four strong defaults, then two more variants, then the new ga and de, their first
    records renamed), then by issue 34 (auto, then auto-dim and coordinate, then auto-sep), then by cmaes-cube when
    cmaes moved to the box: the records of the methods they added carry the grown experiments' fingerprints, the
    newest on the last one's, every other record (the former methods' under their new names among them) the one of
    the experiment before them. The records remade under new defaults (:data:`REMAKES`) carry the fingerprint of
    the experiment they were remade in, and are read as they were before."""
    exp = load_experiment(ROOT / "experiments" / "paper.toml")
    manifest = json.loads((ROOT / "results" / "paper" / "experiment.json").read_text())
    assert exp.fingerprint == manifest["fingerprint"]
    records = _records("paper")
    assert len(records) == len(exp.grid())
    records = _remade("paper", records, exp.fingerprint, {"chains8-"})  # made again in this experiment
    assert {r["method"] for r in records if r["fingerprint"] == exp.fingerprint} == GROWN_PAPER
    records = [r for r in records if r["method"] not in GROWN_PAPER]  # the history below is of the others
    (newest,) = {r["fingerprint"] for r in records if r["method"] in NEWEST_PAPER}
    records = _remade("paper", records, newest, {"pop150-", "box-"})
    base = {r["fingerprint"] for r in records if r["method"] not in ADDED["paper"]}
    added = {r["fingerprint"] for r in records if r["method"] in ADDED["paper"]}
    assert len(base) == 1 and not base & added  # grown seven times
    assert {r["method"] for r in records if r["fingerprint"] == newest} == NEWEST_PAPER
    (previous,) = {r["fingerprint"] for r in records if r["method"] in PREVIOUS_PAPER}
    assert {r["method"] for r in records if r["fingerprint"] == previous} == PREVIOUS_PAPER
    (auto,) = {r["fingerprint"] for r in records if r["method"] in NEWEST}
    assert {r["method"] for r in records if r["fingerprint"] == auto} == NEWEST
    (before,) = {r["fingerprint"] for r in records if r["method"] in BEFORE}
    assert {r["method"] for r in records if r["fingerprint"] == before} == BEFORE


def test_the_heldout_experiment_is_the_committed_one():
    """The held-out runs were first made on a CPU whose ``np.arctan2`` (SIMD code) put one robot's heading of
    ``crossing-test-0`` one ulp off the correctly rounded value that the families now use everywhere. Grown
    into the same directory, the experiment set those 45 cells aside as changed and ran them again: the other
    records carry the fingerprint of the experiment with the one-ulp heading, and nothing else differs. Grown
    again by issue 33, the records of the seven methods it added carry a newer fingerprint, and those of the
    new ga and de, run after their first records were renamed ga-g3pcx and de-lshade, the newest. The
    6-robot ``line-test-0`` was run again, every method, when fleets of 6 to 10 robots got the blocked ranging
    update (new rounding): its 95 records carry the newest fingerprint, the former ones are set aside; so do
    ga's 50, made again when its population became 150, cmaes's and cmaes+slsqp's 100, made again when
    CMA-ES moved to the box, and sa's 50, made again when its chains became 8 (:func:`_remade`)."""
    exp = load_experiment(ROOT / "experiments" / "heldout.toml")
    manifest = json.loads((ROOT / "results" / "heldout" / "experiment.json").read_text())
    assert exp.fingerprint == manifest["fingerprint"]
    assert {k: v.to_dict() for k, v in exp.scenarios.items()} == manifest["scenarios"]
    records = _remade("heldout", _records("heldout"), exp.fingerprint)
    assert len(records) == len(exp.grid()) == 950  # 450, 9 methods x 50 added by issue 33, auto's 50 by issue 34
    rerun = [r for r in records if r["scenario"] == "line-test-0"]
    assert len(rerun) == 95 and {r["fingerprint"] for r in rerun} == {exp.fingerprint}
    (former,) = (ROOT / "results" / "heldout").glob("runs.jsonl.rounding-n6-*")
    former = [json.loads(line) for line in former.read_text().splitlines()]
    assert {(r["method"], r["seed"]) for r in former} == {(r["method"], r["seed"]) for r in rerun}
    assert {r["scenario"] for r in former} == {"line-test-0"}
    records = [r for r in records if r["scenario"] != "line-test-0"] + former  # the history below is of these
    assert {r["method"] for r in records if r["fingerprint"] == exp.fingerprint} == NEWEST
    (before,) = {r["fingerprint"] for r in records if r["method"] in BEFORE}
    assert {r["method"] for r in records if r["fingerprint"] == before} == BEFORE
    issue33 = {r["fingerprint"] for r in records if r["method"] in ADDED["heldout"] - NEWEST - BEFORE}
    assert len(issue33) == 1 and not issue33 & {exp.fingerprint, before}
    grown = {r["fingerprint"] for r in records if r["scenario"] == "crossing-test-0" and r["method"] == "mbh"}
    older = [r for r in records if r["fingerprint"] not in grown | issue33 | {exp.fingerprint, before}]
    assert len({r["fingerprint"] for r in older}) <= 1
    assert not [r for r in older if r["scenario"] == "crossing-test-0" or r["method"] == "scipy:dual_annealing"]
    (aside,) = (ROOT / "results" / "heldout").glob("runs.jsonl.changed-*")
    before = [json.loads(line) for line in aside.read_text().splitlines()]
    assert {r["scenario"] for r in before} == {"crossing-test-0"} and {r["fingerprint"] for r in before} == {
        r["fingerprint"] for r in older
    }


def test_the_bbob_experiment_resumes_from_its_committed_records():
    """Rerunning ``bbob.toml`` into ``results/bbob`` runs nothing: every cell of its grid has its record, and
    its plugins are the bytes those records ran with (a plugin's version is the hash of its file, so a
    reformatted plugin would set aside and rerun every record of the study)."""
    pytest.importorskip("cocoex")
    from globalcoop.experiment.cell import Cell

    manifest = json.loads((ROOT / "results" / "bbob" / "experiment.json").read_text())
    for plugin in manifest["plugins"]:
        source = (ROOT / "results" / "bbob" / plugin["path"]).resolve()
        assert hashlib.sha256(source.read_bytes()).hexdigest()[:12] == plugin["version"], plugin["name"]
    exp = load_experiment(ROOT / "experiments" / "bbob.toml")
    assert exp.fingerprint == manifest["fingerprint"]
    records = _records("bbob")
    assert sorted(r["cell"] for r in records) == sorted(Cell.of(exp, spec).id for spec in exp.grid())


def _reproduce(name: str, scenario: str, guess: str, method: str, mode: str, k: int) -> None:
    """Run the cell again and compare it with its committed record, field by field."""
    exp = load_experiment(ROOT / "experiments" / f"{name}.toml")
    spec = RunSpec(scenario, guess, method, mode, exp.seeds[k])
    (old,) = [
        r
        for r in _records(name)
        if tuple(r[f] for f in ("scenario", "guess", "method", "constraints", "seed")) == spec.key
    ]
    tols = {"ineq_tol": exp.ineq_tol, "eq_tol": exp.eq_tol}
    new = run_one(exp.name, exp.scenarios[scenario], spec, exp.budget, exp.methods[method], tols, exp.fingerprint)
    assert new["error"] is None
    assert (new["fun"], new["nfev"], new["feasible"]) == (old["fun"], old["nfev"], old["feasible"])
    assert new["x"] == old["x"]
    assert new["history"] == old["history"]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "scenario", "guess", "method", "mode", "k"), CELLS)
def test_committed_cell_reproduces(name, scenario, guess, method, mode, k):
    cell = (name, scenario, guess, method, mode, k)
    pytest.importorskip("pygmo") if method.startswith("pygmo:") else None
    if cell not in PORTABLE and not _avx512():
        pytest.skip(
            "made where numpy runs AVX-512 code, where it reproduces; numpy here has none, whose rounding "
            "this run follows (see the module's docstring)"
        )
    if cell in BLAS_AVX512 and not _blas_avx512():
        # OpenBLAS reads its kernel choice once, when it loads: only a new process can take the records'
        env = {**os.environ, "OPENBLAS_CORETYPE": "SkylakeX", "PYTHONPATH": str(ROOT)}
        code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_reproduce as t; "
        code += f"assert t._blas_avx512(), 'OpenBLAS took no AVX-512 kernels'; t._reproduce(*{cell!r})"
        done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        return
    _reproduce(*cell)
