"""The run directory and its records: the one owner of ``runs.jsonl``, the manifest, the lock and set-aside files.

A run directory holds ``runs.jsonl``, one JSON record a finished run
(:func:`run_record`), appended and fsynced by the one process that holds the
directory's lock (:class:`DirectoryLock`), and ``experiment.json``, the
manifest (:func:`read_manifest`): the experiment's fingerprint and its
scenario definitions, so that the directory can be reported and validated
without its experiment file. Everything that reads or writes a run directory
goes through this module.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._checks import choice
from .._checks import path as as_path
from .._io import atomic_write
from ..errors import GlobalcoopError
from ..robots.problem import OBJECTIVES
from ..robots.scenario import Scenario, scenario_from_dict
from .plugins import Plugin, import_plugins

__all__ = [
    "MANIFEST",
    "RUNS_FILE",
    "RUN_KEY",
    "DirectoryLock",
    "RunsScan",
    "best_run",
    "directory_scenarios",
    "failed_record",
    "finish_interrupted_move",
    "read_manifest",
    "read_runs",
    "record_base",
    "record_key",
    "run_record",
    "scan_runs",
    "set_aside",
    "set_lines_aside",
]

RUNS_FILE = "runs.jsonl"

#: The fields that identify a run, in records and in :class:`RunSpec`.
RUN_KEY = ("scenario", "guess", "method", "constraints", "seed")

MANIFEST = "experiment.json"


def record_key(record: dict) -> tuple:
    """The :data:`RUN_KEY` of a runs-file record."""
    return tuple(record[f] for f in RUN_KEY)


def jsonable(v: float) -> float | None:
    """A number as a record holds it: ``None`` for a non-finite one (JSON has no ``inf``)."""
    return float(v) if math.isfinite(v) else None


def record_base(exp_name: str, fingerprint: str | None, spec, budget: int, options: dict, initial_cost, versions):
    """The fields of a record that say what was run: experiment, cell key, budget, options, start, versions."""
    return {
        "experiment": exp_name,
        "fingerprint": fingerprint,
        "scenario": spec.scenario,
        "guess": spec.guess,
        "method": spec.method,
        "constraints": spec.constraints,
        "seed": spec.seed,
        "budget": budget,
        "options": options,
        "initial_cost": initial_cost,
        "versions": versions,
    }


def run_record(r) -> dict[str, Any]:
    """The record fields of a finished run's :class:`~globalcoop.optimize.Result`."""
    return {
        "fun": jsonable(r.fun),
        "feasible": r.feasible,
        "success": r.success,
        "message": r.message,
        "nfev": r.nfev,
        "njev": r.njev,
        "nit": r.nit,
        "max_violation": jsonable(r.max_violation),
        "violations": {k: jsonable(v) for k, v in r.violations.items()},
        "wall_time": r.wall_time,
        "x": [float(v) for v in r.x],
        "history": [[n, f] for n, f in r.history],
        "error": r.error,
    }


def failed_record(exc: BaseException) -> dict[str, Any]:
    """The record fields of a run that raised before it had a result."""
    return {
        "fun": None,
        "feasible": False,
        "success": False,
        "message": "",
        "nfev": 0,
        "njev": 0,
        "nit": 0,
        "max_violation": None,
        "violations": {},
        "wall_time": 0.0,
        "x": None,
        "history": [],
        "error": f"{type(exc).__name__}: {exc}",
    }


#: At most this many distinct warnings are kept in a record, each message cut to :data:`WARNING_CHARS`.
MAX_WARNINGS, WARNING_CHARS = 5, 160


def warning_summary(caught: list[warnings.WarningMessage]) -> list[dict[str, Any]]:
    """Distinct warnings of a run, in order of first appearance: category, first message line, count."""
    seen: dict[tuple[str, str], int] = {}
    for w in caught:
        key = (w.category.__name__, str(w.message).strip().split("\n")[0][:WARNING_CHARS])
        seen[key] = seen.get(key, 0) + 1
    return [{"category": c, "message": m, "count": n} for (c, m), n in list(seen.items())[:MAX_WARNINGS]]


@dataclass(frozen=True)
class RunsScan:
    """What a runs file holds: its complete records and the lines that are not records.

    Attributes
    ----------
    records : list of dict
        Every complete line that is a record, in file order.
    rejected : list of (int, str, str)
        ``(line number, line, reason)`` of complete lines that are not
        records (corrupt JSON, or JSON that is not a run record).
    partial_tail : bool
        The file ends in a line without its newline (a run killed mid-write).
    """

    records: list[dict]
    rejected: list[tuple[int, str, str]]
    partial_tail: bool
    #: the line number of each record, in the same order
    lines: list[int] = field(default_factory=list)


def _not_a_record(obj) -> str | None:
    """Why ``obj`` is not a run record, or None if it is one."""
    if not isinstance(obj, dict):
        return f"a JSON {type(obj).__name__}, not a record"
    missing = [k for k in (*RUN_KEY, "fun", "feasible", "nfev", "history") if k not in obj]
    if missing:
        return f"no field {missing[0]!r}"
    for k in ("scenario", "guess", "method", "constraints"):
        if not isinstance(obj[k], str):
            return f"field {k!r} is not a string"
    if isinstance(obj["seed"], bool) or not isinstance(obj["seed"], int):
        return "field 'seed' is not an integer"
    if obj["fun"] is not None and (isinstance(obj["fun"], bool) or not isinstance(obj["fun"], (int, float))):
        return "field 'fun' is not a number"
    if not isinstance(obj["feasible"], bool) or not isinstance(obj["history"], list):
        return "field 'feasible' or 'history' has the wrong type"
    return None


def scan_runs(path: str | Path) -> RunsScan:
    """Read a runs file without ever failing on its content (see :class:`RunsScan`)."""
    path = Path(path)
    if not path.exists():
        return RunsScan([], [], False)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise GlobalcoopError(f"{path}: cannot read the runs file: {exc}") from None
    lines = text.splitlines(keepends=True)
    partial = bool(lines) and not lines[-1].endswith("\n")
    if partial:
        lines = lines[:-1]
    records, rejected, numbers = [], [], []
    for no, line in enumerate(lines, start=1):
        try:
            obj = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            rejected.append((no, line, "not valid JSON"))
            continue
        why = _not_a_record(obj)
        if why is None:
            records.append(obj)
            numbers.append(no)
        else:
            rejected.append((no, line, why))
    return RunsScan(records, rejected, partial, numbers)


def read_runs(path: str | Path, *, warn: bool = True) -> list[dict]:
    """Complete records of a runs file, each run key once.

    A partial last line (a killed run) is ignored. A line that is not a
    record, and a repeated run key (only the first counts), is skipped with a
    warning naming the file and the line.
    """
    scan = scan_runs(path)
    if warn:
        for no, _, why in scan.rejected:
            warnings.warn(f"{path}:{no}: skipped, not a run record ({why})", stacklevel=2)
    out, seen = [], {}
    for i, r in enumerate(scan.records):
        k = record_key(r)
        if k in seen:
            if warn:
                warnings.warn(
                    f"{path}: run {dict(zip(RUN_KEY, k, strict=True))} is recorded more than once; "
                    f"counting it once (record {seen[k] + 1})",
                    stacklevel=2,
                )
            continue
        seen[k] = i
        out.append(r)
    return out


def drop_partial_tail(path: Path) -> None:
    """Cut a line left without its newline by a killed run; the next run redoes that run."""
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)


def _archive_name(runs: Path, kind: str = "") -> Path:
    """A name beside ``runs`` that no file has: ``runs.jsonl.<kind><time>``, then ``-2``, ``-3`` ... if taken."""
    stamp = kind + time.strftime("%Y%m%d-%H%M%S")
    for k in range(1, 10_000):
        cand = runs.with_name(f"{runs.name}.{stamp}" + (f"-{k}" if k > 1 else ""))
        if not cand.exists():
            return cand
    raise GlobalcoopError(f"{runs.parent}: cannot find a free archive name for {runs.name}")


def _journal(runs: Path) -> Path:
    """``runs.jsonl.moving``: which file records are being moved into, while they are."""
    return runs.with_name(runs.name + ".moving")


def _begin_move(runs: Path, dst: Path) -> None:
    atomic_write(_journal(runs), json.dumps({"to": dst.name}) + "\n")


def _end_move(runs: Path) -> None:
    _journal(runs).unlink(missing_ok=True)


def finish_interrupted_move(runs: Path) -> int:
    """Complete a move of records out of ``runs`` that a kill interrupted; returns the lines it dropped.

    Every move (:func:`set_aside`, :func:`set_lines_aside`,
    :func:`keep_rejected_aside`) names its destination in a journal before it
    writes, and removes the journal when the runs file no longer holds what
    it moved. A journal found at the start of a run means the move may have
    stopped half-way: the lines the destination holds already are dropped
    from the runs file (a whole file set aside by a hard link is unlinked),
    and the rest stay, so that no record is in two files and none is in
    neither.
    """
    journal = _journal(runs)
    if not journal.exists():
        return 0
    try:
        dst = runs.with_name(json.loads(journal.read_text(encoding="utf-8"))["to"])
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        dst = None  # written atomically, so never half a journal; one that is not ours names nothing
    dropped = 0
    if dst is not None and dst.is_file() and runs.is_file():
        if os.path.samefile(runs, dst):  # the hard link was made, the unlink was not
            dropped = len(runs.read_bytes().splitlines())
            runs.unlink()
        else:
            moved = {ln.rstrip("\r\n") for ln in dst.read_text(encoding="utf-8", errors="replace").splitlines()}
            moved.discard("")
            lines = runs.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
            keep = [ln for ln in lines if ln.rstrip("\r\n") not in moved]
            dropped = len(lines) - len(keep)
            if dropped:
                atomic_write(runs, "".join(keep))
    journal.unlink()
    return dropped


def set_aside(src: Path) -> Path:
    """Move ``src`` to a fresh archive name; never replaces an existing file (a hard link fails if it exists)."""
    while True:
        dst = _archive_name(src)
        _begin_move(src, dst)
        try:
            os.link(src, dst)
        except FileExistsError:
            continue  # taken between the check and the link: try the next name
        src.unlink()
        _end_move(src)
        return dst


class DirectoryLock:
    """An exclusive, non-blocking ``flock`` on ``DIR/.lock`` while a runner writes into ``DIR``.

    The kernel releases it when the process ends, however it ends, so a
    killed runner never leaves a stale lock.
    """

    def __init__(self, directory: Path) -> None:
        self.path = directory / ".lock"
        self._fh = None

    def __enter__(self):
        import fcntl

        try:  # never through a symlink: a link planted as .lock would have us truncate its target
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as exc:
            raise GlobalcoopError(
                f"{self.path}: cannot open the lock file ({exc.strerror}"
                + ("; it is a symlink, which is refused" if self.path.is_symlink() else "")
                + ")"
            ) from None
        fh = open(fd, "a+", encoding="utf-8")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise GlobalcoopError(
                f"{self.path.parent}: another globalcoop run is writing into this directory ({holder}); "
                "wait for it to finish, or use another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc):
        self._fh.close()


def read_manifest(manifest: Path) -> dict | None:
    if not manifest.exists():
        return None
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GlobalcoopError(
            f"{manifest}: unreadable experiment manifest ({exc}); delete it to let the runs in "
            f"{manifest.parent / RUNS_FILE} be checked against the experiment again, or use --force"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), str):
        raise GlobalcoopError(f"{manifest}: not an experiment manifest (no 'fingerprint'); delete it or use --force")
    return data


def keep_rejected_aside(runs: Path, rejected: list[tuple[int, str, str]]) -> None:
    """Append the non-record lines to ``runs.jsonl.rejected`` and rewrite the runs file without them."""
    aside = runs.with_name(runs.name + ".rejected")
    _begin_move(runs, aside)
    with open(aside, "a", encoding="utf-8") as fh:
        for no, line, why in rejected:
            fh.write(line if line.endswith("\n") else line + "\n")
            warnings.warn(f"{runs}:{no}: not a run record ({why}); kept aside in {aside.name}", stacklevel=3)
        fh.flush()
        os.fsync(fh.fileno())
    drop = {no for no, _, _ in rejected}
    lines = runs.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
    atomic_write(runs, "".join(line for no, line in enumerate(lines, start=1) if no not in drop))
    _end_move(runs)


def directory_scenarios(directory: str | Path) -> dict[str, Scenario]:
    """The scenarios a run directory's manifest defines, after importing its recorded plugins.

    Report and validation use them, so a directory is self-contained: its
    scenario files may have moved or changed. Older manifests without
    definitions give an empty mapping (names are then looked up as registered).
    """
    manifest = Path(directory) / MANIFEST
    try:
        data = read_manifest(manifest)
    except GlobalcoopError as exc:  # the runs are still there: report them, say why no definitions
        warnings.warn(str(exc), stacklevel=2)
        return {}
    if not data:
        return {}
    for p in data.get("plugins", []):
        try:
            path = p.get("path")
            if path and not Path(path).is_absolute():  # kept relative to the directory
                path = str((Path(directory) / path).resolve())
            import_plugins((Plugin(p["name"], path, p.get("version", "")),))
        except (GlobalcoopError, KeyError, TypeError) as exc:
            warnings.warn(f"{manifest}: plugin {p!r} could not be imported: {exc}", stacklevel=2)
    out = {}
    for name, d in (data.get("scenarios") or {}).items():
        try:
            out[name] = scenario_from_dict(dict(d), source=f"{manifest} (scenario {name!r})")
        except (GlobalcoopError, TypeError, AttributeError) as exc:
            warnings.warn(f"{manifest}: scenario {name!r} cannot be rebuilt: {exc}", stacklevel=2)
    return out


def set_lines_aside(runs: Path, numbers: list[int], kind: str = "changed-") -> Path:
    """Move the lines ``numbers`` (1-based) of ``runs`` into a new file ``runs.jsonl.<kind><time>``; returns it.

    The new file is written and fsynced before the runs file is rewritten
    without those lines, so a line is always in one of the two.
    """
    drop = set(numbers)
    lines = runs.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
    while True:
        dst = _archive_name(runs, kind)
        _begin_move(runs, dst)
        try:
            with open(dst, "x", encoding="utf-8") as fh:
                fh.writelines(line for no, line in enumerate(lines, start=1) if no in drop)
                fh.flush()
                os.fsync(fh.fileno())
            break
        except FileExistsError:
            continue  # taken between the check and the open: try the next name
    atomic_write(runs, "".join(line for no, line in enumerate(lines, start=1) if no not in drop))
    _end_move(runs)
    return dst


def best_run(directory: str | Path, scenario: str | Scenario, *, objective: str = "planned") -> dict:
    """The record of the best strictly feasible run of ``scenario`` in a run directory: where to start a refinement.

    Plan, then refine: ``x0 = problem.from_full(np.array(best_run(d, sc)["x"]))`` starts a run (on the
    Monte-Carlo objective, on the perturbed plan, or with another method) from the best trajectory an
    earlier experiment planned.

    Parameters
    ----------
    directory : str or Path
        A run directory (its ``runs.jsonl`` and ``experiment.json``).
    scenario : str or Scenario
        The scenario's name, or the scenario itself: then the directory's definition of that name
        (its manifest's) must be the same scenario, number for number.
    objective : str
        The objective the run minimised: ``"planned"`` (the default), ``"monte-carlo"``, ``"perturbed"``
        or ``"unscented"``.

    Returns
    -------
    dict
        The record (its ``x`` is the full ``U``, shape (2nm,)).

    Raises
    ------
    GlobalcoopError
        Naming the directory when it holds no such run, or defines the scenario differently.
    """
    directory = as_path(directory, "directory")
    choice(objective, "objective", OBJECTIVES)
    name = scenario.name if isinstance(scenario, Scenario) else scenario
    if not isinstance(name, str):
        raise GlobalcoopError(f"scenario: expected a name or a Scenario, got {type(scenario).__name__}")
    runs = directory / RUNS_FILE
    if not runs.is_file():
        raise GlobalcoopError(f"{directory}: no {RUNS_FILE} (not a run directory)")
    if isinstance(scenario, Scenario):
        defined = directory_scenarios(directory).get(name)
        if defined is not None and defined.to_dict() != scenario.to_dict():
            raise GlobalcoopError(f"{directory}: its scenario {name!r} is defined with other numbers than the given")
    found = [
        r
        for r in read_runs(runs)
        if r.get("scenario") == name
        and r.get("error") is None
        and r.get("feasible")
        and r.get("x") is not None
        and r.get("objective", "planned") == objective
        and isinstance(r.get("fun"), (int, float))
    ]
    if not found:
        raise GlobalcoopError(f"{directory}: no strictly feasible {objective} run of scenario {name!r}")
    return min(found, key=lambda r: (r["fun"], r["method"], r["seed"]))
