"""Give the committed records of the replaced methods their new names (issue 33), so that nothing runs twice.

``de``, ``ga``, ``sa`` and ``cmaes`` now name the strong variants; the
algorithms that made the committed records stay registered under explicit
names, unchanged to the bit: ``de-best1bin``, ``ga-sbx``, ``sa-metropolis``
and ``cmaes-ipop``. This script renames those records in a run directory's
``runs.jsonl`` and rebuilds their cell identifiers, after checking that the
rebuild gives every other record its stored identifier (so the rule it
uses is the runner's). The file is replaced atomically (git keeps the old one).

Later renames give ``--map`` (``old=new`` pairs separated by commas): the
second, when ``de`` took jSO's archive rate and ``ga`` its SBX offspring,
moved their records to ``de-lshade`` and ``ga-g3pcx``.

Usage::

    python experiments/rename_methods.py results/bbob results/paper results/heldout
    python experiments/rename_methods.py --map de=de-lshade,ga=ga-g3pcx results/bbob results/paper results/heldout
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from globalcoop.experiment.cell import problem_tolerances, record_cell
from globalcoop.optimize.problem import EQ_TOL, INEQ_TOL

RENAMES = {"de": "de-best1bin", "ga": "ga-sbx", "sa": "sa-metropolis", "cmaes": "cmaes-ipop"}


def rebuilt_cell(record: dict, defined: dict[str, dict]) -> str:
    """The cell a record's fields give, under the tolerance rule its problem runs by (issue 35: COCO's own)."""
    ineq, eq = (INEQ_TOL, EQ_TOL) if record["scenario"] in defined else problem_tolerances(record["scenario"])
    return record_cell(record, defined, {"ineq_tol": ineq, "eq_tol": eq})


def rename(directory: Path, renames: dict[str, str] = RENAMES) -> int:
    runs = directory / "runs.jsonl"
    manifest = json.loads((directory / "experiment.json").read_text())
    defined = manifest.get("scenarios") or {}
    lines = runs.read_text().splitlines()
    out, renamed = [], 0
    for no, line in enumerate(lines, 1):
        if not line.strip():
            continue
        r = json.loads(line)
        if r.get("method") in renames:
            r["method"] = renames[r["method"]]
            if "cell" in r:
                stored = r.pop("cell")
                r["cell"] = rebuilt_cell(r, defined)
                assert r["cell"] != stored
            renamed += 1
        elif "cell" in r:
            stored = r.pop("cell")
            rebuilt = rebuilt_cell(r, defined)
            if rebuilt != stored:
                raise SystemExit(f"{runs}:{no}: the rebuilt cell differs from the stored one; nothing renamed")
            r["cell"] = stored
        out.append(json.dumps(r))
    tmp = runs.with_name("runs.jsonl.tmp")
    tmp.write_text("\n".join(out) + "\n")
    os.replace(tmp, runs)
    return renamed


def main(argv: list[str]) -> int:
    renames = RENAMES
    if argv[:1] == ["--map"]:
        renames = dict(pair.split("=", 1) for pair in argv[1].split(","))
        argv = argv[2:]
    for d in argv:
        print(f"{d}: {rename(Path(d), renames)} record(s) renamed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
