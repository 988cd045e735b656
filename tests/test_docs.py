"""The documentation site builds, with every warning an error (Sphinx, numpydoc, the pydata theme)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_the_sphinx_site_builds_without_a_warning(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(tmp_path / "html")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    page = (tmp_path / "html" / "api" / "optimize.html").read_text(encoding="utf-8")
    assert "globalcoop.optimize.minimize" in page and "Parameters" in page  # numpydoc rendered the API
    assert (tmp_path / "html" / "architecture.html").exists()
    # every public name of ``import globalcoop as gc`` has its reference entry
    from sphinx.util.inventory import InventoryFile

    import globalcoop as gc

    with open(tmp_path / "html" / "objects.inv", "rb") as fh:
        inventory = InventoryFile.load(fh, "", lambda *parts: "/".join(parts))
    documented = (
        {name.rsplit(".", 1)[-1] for kind in inventory.values() for name in kind}
        if isinstance(inventory, dict)
        else {item.name.rsplit(".", 1)[-1] for item in inventory}
    )
    missing = [n for n in gc.__all__ if n not in documented]
    assert not missing, f"no reference entry for {missing}"


def test_the_problem_contract_pages_examples_run():
    import re

    text = (DOCS / "problems.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 2
    for block in blocks:  # each block stands alone, as a reader would paste it
        exec(compile(block, str(DOCS / "problems.md"), "exec"), {})


ROOT = DOCS.parent


def test_the_readmes_taste_runs(tmp_path, monkeypatch):
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"## A taste\n\n```python\n(.*?)```", text, re.S)
    monkeypatch.chdir(tmp_path)  # it writes runs/taste
    exec(compile(block, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "taste" / "runs.jsonl").exists()


def test_the_findings_gains_table_is_the_committed_summarys():
    """Every gain quoted in the paper-cases table of docs/findings.md is the committed summary's, to its 2 decimals."""
    import csv
    import re

    rows = list(csv.DictReader((ROOT / "results" / "paper" / "summary.csv").open(encoding="utf-8")))
    gain = {(r["scenario"], r["guess"], r["method"], r["constraints"]): float(r["improvement_om"]) for r in rows}
    text = (DOCS / "findings.md").read_text(encoding="utf-8")
    table = text[text.index("| method | case1 from straight") :].split("\n\n")[0].splitlines()[2:]
    cells = [("case1", "straight"), ("case2", "straight"), ("case2", "drive-then-range")]
    checked = 0
    for line in table:
        parts = [p.strip() for p in line.strip("|").split("|")]
        method = re.search(r"`([^`]+)`", parts[0]).group(1)
        for (scen, guess), cell in zip(cells, parts[1:], strict=True):
            for mode, quoted in zip(("repair", "penalty"), cell.replace("*", "").split("/"), strict=True):
                value = round(gain[(scen, guess, method, mode)], 2) + 0.0  # -0.00 is quoted as 0.00
                assert value == float(quoted), (method, scen, guess, mode, value, quoted)
                checked += 1
    assert checked == len(table) * 3 * 2 and len(table) >= 17  # every method of the paper grid


def test_the_results_schema_names_every_field_of_a_record_and_of_the_manifest(tmp_path):
    import json

    import globalcoop as gc

    schema = (DOCS / "schema.md").read_text(encoding="utf-8")
    exp = gc.Experiment(name="schema", problems=["case1", "pymoo:g6"], methods=["sa"], seeds=1, budget=60)
    gc.run_experiment(exp, tmp_path / "a", quiet=True)
    mc = gc.Experiment(
        name="mc",
        scenarios=["case1"],
        methods=["sa"],
        seeds=1,
        budget=8,
        objective={"kind": "monte-carlo", "trials": 10},
    )
    gc.run_experiment(mc, tmp_path / "b", quiet=True)
    keys = set()
    for d in ("a", "b"):
        keys |= {k for line in (tmp_path / d / "runs.jsonl").read_text().splitlines() for k in json.loads(line)}
        keys |= set(json.loads((tmp_path / d / "experiment.json").read_text()))
    missing = sorted(k for k in keys if f"| `{k}` |" not in schema)
    assert not missing, f"fields without a row in docs/schema.md: {missing}"
    assert {"cell", "target", "simulations", "objective_options"} <= keys  # the optional ones were exercised


def _numbers_of_the_results() -> set[str]:
    """Every number written in the committed results (reports, tables, validation, bench), as it could be quoted:
    rounded to 0 to 4 decimals, with and without its sign, to 1 to 3 significant digits, and as a percentage."""
    import math
    import re

    out: set[str] = set()
    for p in (ROOT / "results").rglob("*"):
        if p.suffix not in (".csv", ".md", ".json") or p.name == "runs.jsonl":
            continue
        for tok in re.findall(r"[-+]?\d[\d,]*\.?\d*(?:e[-+]?\d+)?", p.read_text(encoding="utf-8", errors="replace")):
            try:
                x = float(tok.replace(",", ""))
            except ValueError:
                continue
            if not math.isfinite(x):
                continue
            for d in range(5):
                out |= {f"{y:.{d}f}" for y in (x, abs(x))} | {f"{x:+.{d}f}"}
            out |= {f"{x:.{k}g}" for k in (1, 2, 3)}  # small p-values, to significant digits
            out |= {f"{100 * x:.0f}", f"{100 * x:.1f}"}
    return out


def test_every_decimal_the_findings_quote_is_in_the_committed_results():
    """A number in docs/findings.md (or the README's summary of it) that no results file holds is stale.

    Two tables are derived rather than copied, and each has its own test that recomputes it: the
    validation gains (from the validation files) and the filter comparison (from ``gc.validate``).
    """
    import re

    text = (DOCS / "findings.md").read_text(encoding="utf-8")
    checked = text
    for head in ("| scenario (best trajectory) | predicted", "| filter | empirical ln det"):
        checked = checked.replace(checked[checked.index(head) :].split("\n\n")[0], "")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    checked += readme[readme.index("## What the experiments say") : readme.index("## Where everything is")]
    known = _numbers_of_the_results()
    quoted = re.findall(r"(?<![\w.])[-+]?\d+\.\d+(?![\w.])", checked)
    stale = sorted({q for q in quoted if q not in known and q.lstrip("+-") not in known})
    assert len(quoted) > 150 and not stale, f"numbers in docs/findings.md found in no results file: {stale}"


def test_the_findings_filter_table_is_what_validate_gives():
    """The filter comparison of docs/findings.md ("Planning for the filter that runs"), recomputed."""
    import globalcoop as gc

    text = (DOCS / "findings.md").read_text(encoding="utf-8")
    rows = text[text.index("| filter | empirical ln det") :].split("\n\n")[0].splitlines()[2:]
    sc = gc.get_scenario("case1")
    for row, f in zip(rows, ("ekf", "iekf", "ukf"), strict=True):
        v = gc.validate(sc, sc.initial_guess("straight"), trials=2000, seed=0, filter=f)
        lo, hi = v.empirical_interval
        nlo, nhi = v.nees_bootstrap
        expected = (
            f"| `{f}` | {v.empirical_logdet:.2f} [{lo:.2f}, {hi:.2f}] | {v.filter_logdet:.2f} | "
            f"{v.mean_filter_logdet:.2f} | {v.nees_mean:.2f} [{nlo:.2f}, {nhi:.2f}] | "
            f"{v.nees_observable:.2f} / {v.nees_unobservable:.2f} |"
        )
        assert row == expected


def test_the_findings_validation_gains_are_the_committed_validations():
    """Each row of the gains table (best planned trajectory over the straight guess, UKF), from validation.csv."""
    import pandas as pd
    from scipy.stats import spearmanr

    text = (DOCS / "findings.md").read_text(encoding="utf-8")
    rows = text[text.index("| scenario (best trajectory) | predicted") :].split("\n\n")[0].splitlines()[2:]
    expected = {}
    for d in ("paper", "heldout"):
        t = pd.read_csv(ROOT / "results" / d / "validation.csv")
        t = t[t["filter"] == "ukf"]
        for scen, g in t.groupby("scenario"):
            ol, tr = (g[g.control == c].set_index("trajectory") for c in ("open-loop", "tracking"))
            opt = ol[~ol.index.str.startswith("guess:")]
            best, guess = opt["predicted_logdet"].idxmin(), "guess: straight"

            def gain(x, col, best=best, guess=guess):
                return x.loc[guess, col] - x.loc[best, col]

            def cell(x, best=best, guess=guess):
                lo = x.loc[guess, "empirical_lo"] - x.loc[best, "empirical_hi"]
                hi = x.loc[guess, "empirical_hi"] - x.loc[best, "empirical_lo"]
                return f"{gain(x, 'empirical_logdet'):.2f} [{lo:.2f}, {hi:.2f}]"

            rho = spearmanr(opt["predicted_logdet"], opt["empirical_logdet"]).statistic
            expected[scen] = (best, f"{gain(ol, 'predicted_logdet'):.2f}", cell(ol), cell(tr), f"{rho:.2f}")
    assert len(rows) >= 9
    for row in rows:
        parts = [p.strip() for p in row.strip("|").split("|")]
        scen = parts[0].split(" (")[0]
        best, *numbers = expected[scen]
        assert f"`{best}`" in parts[0] and parts[1:] == numbers, (scen, parts, expected[scen])


def test_the_seeds_of_the_quick_start_and_the_best_known_costs_the_docs_quote_are_current():
    """Issue 35's stale figures: a ``--seeds K`` anywhere (docs, README, experiment files' comments) is the quick
    start's, and a best-known cost quoted beside ``best_known("caseN")`` is the shipped one to its digits."""
    import re

    import globalcoop as gc

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    (k,) = set(re.findall(r"--seeds (\d+)", readme.split("## Quick start")[1].split("```")[1]))
    texts = {
        p: p.read_text(encoding="utf-8")
        for p in [ROOT / "README.md", *DOCS.glob("*.md"), *(ROOT / "experiments").glob("*.toml")]
    }
    for path, text in texts.items():
        for m in re.finditer(r"--seeds (\d+)", text):
            assert m.group(1) == k, f"{path.name}: '--seeds {m.group(1)}', the quick start runs --seeds {k}"
        for m in re.finditer(r'best_known\("(case\d)"\)[^\n]*?\((-?\d+\.\d+)\)', text):
            digits = len(m.group(2).split(".")[1])
            assert m.group(2) == f"{gc.best_known(m.group(1))[0]:.{digits}f}", f"{path.name}: {m.group(0)}"
