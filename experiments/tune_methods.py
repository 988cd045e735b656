"""Choose the new methods' defaults on COCO's ``bbob`` training instances (4 to 15), never on those reported (1 to 3).

Each candidate configuration runs once on every ``bbob`` function, in the
given dimensions and training instances, at 1,000 x d evaluations, and is
scored as ``results/bbob`` scores a method: the share of (run, target) pairs
reached, over COCO's 51 targets ``f_opt + 10^k``, ``k`` from 2 to -8. The
printed table is the record of the choice; ``--out`` keeps it as CSV.

Usage::

    python experiments/tune_methods.py de --instances 4-6 --dims 2,5,10,20
    python experiments/tune_methods.py sa --instances 4-6 --dims 2,5,10,20 --out results/tuning/sa.csv

The candidates of each method are listed in :data:`CANDIDATES`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import joblib
import numpy as np

import globalcoop as gc

#: auto before its rugged and rough rules (the auto-plateau runs), and before its plateau rule too (auto-basins)
NO_RUGGED = {"rugged_popsize": 1, "rough_popsize": 1}
BASINS_ONLY = {"plateau_popsize": 1} | NO_RUGGED

#: method -> label -> (registered method, options): the configurations compared for each choice of a default
CANDIDATES: dict[str, dict[str, tuple[str, dict]]] = {
    "de": {
        "lshade": ("de", {"variant": "lshade"}),
        "jso": ("de", {"variant": "jso"}),
        "lshade, no restarts": ("de", {"variant": "lshade", "restarts": False}),
        "jso, init 3d": ("de", {"variant": "jso", "init_size": 3}),
        "jso, init 5d": ("de", {"variant": "jso", "init_size": 5}),
        "jso, init 8d": ("de", {"variant": "jso", "init_size": 8}),
        "lshade, init 5d": ("de", {"variant": "lshade", "init_size": 5}),
        "lshade, init 8d": ("de", {"variant": "lshade", "init_size": 8}),
        "lshade, init 5d, floor 25": ("de", {"variant": "lshade", "init_size": 5, "init_floor": 25}),
        "jso, init 5d, floor 25": ("de", {"variant": "jso", "init_size": 5, "init_floor": 25}),
        "jso, init 5d, floor 25, p 0.11, arc 2.6": (
            "de",
            {"variant": "jso", "init_size": 5, "init_floor": 25, "p_best": 0.11, "archive_rate": 2.6},
        ),
        "jso, init 5d, floor 25, arc 2.6": (
            "de",
            {"variant": "jso", "init_size": 5, "init_floor": 25, "archive_rate": 2.6},
        ),
        "lshade, init 5d, floor 25, cr floor": (
            "de",
            {"variant": "lshade", "init_size": 5, "init_floor": 25, "cr_floor": True},
        ),
        "lshade, init 5d, floor 25, patience 30": ("de", {"patience": 30}),
        "lshade, init 5d, floor 25, patience 60": ("de", {"patience": 60}),
        "lshade, init 5d, floor 25, patience 120": ("de", {"patience": 120}),
        "lshade, init 5d, floor 40": ("de", {"variant": "lshade", "init_size": 5, "init_floor": 40}),
        "lshade (default)": ("de", {}),
        "lshade, p 0.25": ("de", {"p_best": 0.25}),
        "lshade, archive 1.0": ("de", {"archive_rate": 1.0}),
        "lshade, memory 5": ("de", {"memory": 5}),
        "lshade, memory 20": ("de", {"memory": 20}),
    },
    "ga": {  # G3PCX alone, population 300 (ga's default when these ran), is ga-g3pcx
        "g3pcx, 1 family a batch": ("ga-g3pcx", {"families": 1}),
        "g3pcx, 2 families a batch": ("ga-g3pcx", {"families": 2}),
        "g3pcx, 1 family, pop 50": ("ga-g3pcx", {"families": 1, "pop_size": 50}),
        "g3pcx, 1 family, pop 30": ("ga-g3pcx", {"families": 1, "pop_size": 30}),
        "g3pcx, 1 family, pop 200": ("ga-g3pcx", {"families": 1, "pop_size": 200}),
        "g3pcx, 1 family, pop 300": ("ga-g3pcx", {"families": 1, "pop_size": 300}),
        "g3pcx, 1 family, pop 400": ("ga-g3pcx", {"families": 1, "pop_size": 400}),
        "g3pcx, 1 family, no restarts": ("ga-g3pcx", {"families": 1, "restarts": False}),
        "g3pcx, pop 300, spread 0.055": ("ga-g3pcx", {"init_spread": 0.055}),
        "g3pcx, pop 300": ("ga-g3pcx", {}),
        "g3pcx, pop 300, no restarts": ("ga-g3pcx", {"restarts": False}),
        "g3pcx, 1 family, pop growth 2": ("ga-g3pcx", {"families": 1, "pop_growth": 2.0}),
        "g3pcx, 1 family, pop 50, growth 2": ("ga-g3pcx", {"families": 1, "pop_size": 50, "pop_growth": 2.0}),
        "g3pcx + sbx, pop 100": ("ga", {"sbx": True, "pop_size": 100}),
        "g3pcx + sbx, pop 150": ("ga", {"sbx": True, "pop_size": 150}),
        "g3pcx + sbx, pop 200": ("ga", {"sbx": True, "pop_size": 200}),
        "g3pcx + sbx, pop 300": ("ga", {"sbx": True, "pop_size": 300}),
    },
    "sa": {
        "chains 1": ("sa", {"chains": 1}),
        "chains 2": ("sa", {"chains": 2}),
        "chains 4": ("sa", {"chains": 4}),
        "chains 8": ("sa", {"chains": 8}),
        "chains 16": ("sa", {"chains": 16}),
        "visit 2.4": ("sa", {"visit": 2.4}),
        "visit 2.8": ("sa", {"visit": 2.8}),
        "restart ratio 1e-3": ("sa", {"restart_temp_ratio": 1e-3}),
        "restart ratio 1e-2": ("sa", {"restart_temp_ratio": 1e-2}),
        "restart ratio 3e-2": ("sa", {"restart_temp_ratio": 3e-2}),
        "initial temp 500": ("sa", {"initial_temp": 500.0}),
        "scale 20": ("sa", {"scale": 20.0}),
        "scipy's dual annealing (reference)": ("scipy:dual_annealing", {}),
    },
    "auto": {
        "cmaes alone": ("auto", {"small_dim": 0, "basins": "none"}),
        "de 0.1, then cmaes": ("auto", {"small_dim": 0, "lead": "de", "lead_share": 0.1}),
        "de 0.2, then cmaes": ("auto", {"small_dim": 0, "lead": "de", "lead_share": 0.2}),
        "de 0.3, then cmaes": ("auto", {"small_dim": 0, "lead": "de", "lead_share": 0.3}),
        "de 0.5, then cmaes": ("auto", {"small_dim": 0, "lead": "de", "lead_share": 0.5}),
        "de alone": ("de", {}),
        "slsqp-multistart 0.1, then cmaes": ("auto", {"lead": "slsqp-multistart", "lead_share": 0.1}),
        "slsqp-multistart 0.2, then cmaes": ("auto", {"lead": "slsqp-multistart", "lead_share": 0.2}),
        "slsqp-multistart 0.3, then cmaes": ("auto", {"lead": "slsqp-multistart", "lead_share": 0.3}),
        "mbh 0.2, then cmaes": ("auto", {"lead": "mbh", "lead_share": 0.2}),
    },
    "auto-separable": {
        "probe, coordinate if separable (default)": ("auto", {"basins": "none"}),
        "no probe": ("auto", {"separable": "none", "basins": "none"}),
    },
    "auto-basins": {
        "no basin probe (auto-sep)": ("auto", {"basins": "none"}),
        "basin probe on 0.1": ("auto", {"basin_share": 0.1} | BASINS_ONLY),
        "basin probe on 0.15": ("auto", {"basin_share": 0.15} | BASINS_ONLY),
        "basin probe on 0.25 (default)": ("auto", BASINS_ONLY),
        "basin probe on 0.25, long 25": ("auto", {"basin_long": 25} | BASINS_ONLY),
        "basin probe on 0.25, long 20": ("auto", {"basin_long": 20} | BASINS_ONLY),
    },
    "auto-plateau": {
        "no plateau rule": ("auto", {"plateau_popsize": 1} | NO_RUGGED),
        "plateau population x2": ("auto", {"plateau_popsize": 2} | NO_RUGGED),
        "plateau population x4": ("auto", {"plateau_popsize": 4} | NO_RUGGED),
        "plateau population x8 (default)": ("auto", NO_RUGGED),
        "plateau population x16": ("auto", {"plateau_popsize": 16} | NO_RUGGED),
        "plateau population x32": ("auto", {"plateau_popsize": 32} | NO_RUGGED),
    },
    "auto-rugged": {
        "no rugged rule": ("auto", NO_RUGGED),
        "rugged population x2": ("auto", {"rugged_popsize": 2, "rough_popsize": 1}),
        "rugged population x4 (default)": ("auto", {"rough_popsize": 1}),
        "rugged population x8": ("auto", {"rugged_popsize": 8, "rough_popsize": 1}),
    },
    "auto-rough": {
        "no rough rule": ("auto", {"rough_popsize": 1}),
        "rough population x4 (default)": ("auto", {}),
    },
    "auto-space": {
        "auto (cmaes on the box)": ("auto", {}),
        "auto, cmaes on the cube": ("auto", {"large": "cmaes-cube"}),
    },
    "cmaes": {
        "bipop, sigma0 0.2": ("cmaes", {"sigma0": 0.2}),
        "ipop, sigma0 0.2": ("cmaes-ipop", {"sigma0": 0.2}),
        "bipop": ("cmaes", {}),
        "bipop, restart sigma 0.2": ("cmaes", {"restart_sigma": 0.2}),
        "bipop, restart sigma 0.3": ("cmaes", {"restart_sigma": 0.3}),
        "bipop, sigma0 0.2, restart sigma 0.2": ("cmaes", {"sigma0": 0.2, "restart_sigma": 0.2}),
        "bipop, sigma0 0.2, box": ("cmaes", {"sigma0": 0.2, "space": "box"}),
        "pycma's own bipop (reference)": ("raw:bipop", {}),
    },
}

#: (group, method, options): defaults that moved after a group's committed table was made, as they were then, under
#: every candidate of that method in the group (its own options win), so that each table reproduces: CMA-ES on the
#: unit cube (before its ``space`` default became the box; ``auto-space`` and the box candidate compare the two) and
#: sa's 4 chains
AS_RUN = [("cmaes", "cmaes", {"space": "cube"}), ("sa", "sa", {"chains": 4})] + [
    (group, "auto", {"large": "cmaes-cube"})
    for group in ("auto", "auto-separable", "auto-basins", "auto-plateau", "auto-rugged", "auto-rough")
]
for _group, _method, _then in AS_RUN:
    for _label, (_m, _options) in CANDIDATES[_group].items():
        if _m == _method:
            CANDIDATES[_group][_label] = (_m, _then | _options)

TARGETS = 10.0 ** np.linspace(2, -8, 51)


def _one(label: str, method: str, options: dict, problem: str, seed: int) -> tuple[str, str, int, float, float, str]:
    from threadpoolctl import threadpool_limits

    if method == "raw:bipop":  # the plugin registers it (in each worker process)
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import raw_bipop  # noqa: F401

    p = gc.get_problem(problem)
    d = p.n_var
    with threadpool_limits(1):
        r = gc.minimize(p, method, budget=1000 * d, seed=seed, options=options)
    share = float(np.mean(r.fun - p.target <= TARGETS))
    return label, problem, d, share, r.wall_time, r.message


def _range(text: str) -> list[int]:
    """``"4-6"``, ``"12,13,17"`` or ``"1-3,7"`` as the numbers they name."""
    out = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        try:
            out += range(int(a), int(b or a) + 1)
        except ValueError:
            script = Path(sys.argv[0]).stem
            raise SystemExit(f"{script}: expected numbers such as 4-6 or 12,13,17, got {text!r}") from None
    return out


def training_instances(text: str) -> list[int]:
    """The bbob instances ``text`` names, all within the training ones (4 to 15), or exit with code 2."""
    instances = _range(text)
    if min(instances) < 4 or max(instances) > 15:
        script = Path(sys.argv[0]).stem
        print(f"{script}: --instances must lie within 4-15 (1-3 are reported, never tuned on)", file=sys.stderr)
        raise SystemExit(2)
    return instances


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("method", choices=sorted(CANDIDATES))
    ap.add_argument("--instances", default="4-6", help="bbob instances, a range within 4-15 (default 4-6)")
    ap.add_argument("--dims", default="2,5,10,20")
    ap.add_argument("--functions", default="1-24")
    ap.add_argument("--only", default=None, help="candidate labels separated by semicolons (default: all)")
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    instances = training_instances(args.instances)
    dims = [int(x) for x in args.dims.split(",")]
    cands = CANDIDATES[args.method]
    if args.only:
        cands = {k: cands[k] for k in args.only.split(";")}
    functions = _range(args.functions)
    problems = [f"coco:bbob_f{f:03d}_i{i:02d}_d{d:02d}" for d in dims for f in functions for i in instances]
    t0 = time.perf_counter()
    jobs = [(label, m, o, p, args.seed + k) for label, (m, o) in cands.items() for k, p in enumerate(problems)]
    rows = joblib.Parallel(n_jobs=args.n_jobs)(joblib.delayed(_one)(*j) for j in jobs)
    import pandas as pd

    df = pd.DataFrame(rows, columns=["candidate", "problem", "dim", "share", "wall_time", "message"])
    table = df.pivot_table(index="candidate", columns="dim", values="share", aggfunc="mean")
    table["all"] = df.groupby("candidate")["share"].mean()
    table["time [s]"] = df.groupby("candidate")["wall_time"].sum()
    print(
        f"{args.method} on bbob instances {args.instances}, dims {args.dims}, 1,000 x d evaluations "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    print(table.round(3).to_string())
    if args.out:
        df.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
