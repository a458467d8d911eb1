"""`visforce sweep`: Monte Carlo draws, gain grids and Optuna studies of either paper's task,
in-process episodes spread over a Dask cluster (a local one by default).

    visforce sweep SPEC.yaml [--draws N] [--workers W] [--address A] [--out DIR]
                   [--study [--trials N]] [--fresh] [--retry-failed] [--rerun CASE_ID]

* The spec (:mod:`visforce_bringup.sweep_spec`, e.g. ``config/sweeps/paper1_mc.yaml``) says
  what is drawn; each case runs :func:`visforce_bringup.sweep_run.run_case` on a worker: the
  episode of :mod:`visforce_bringup.episode` (paper 1) or :mod:`visforce_bringup.sipvs_episode`
  (paper 2), cores only, no DDS, deterministic per seed.
* The engine is Dask distributed. Without ``--address`` (or ``DASK_SCHEDULER_ADDRESS``) the
  sweep starts a ``LocalCluster`` of ``--workers`` processes (default: this machine's cores),
  one thread each, on 127.0.0.1; with it, the same sweep runs on that cluster's workers.
  ``--workers 0`` runs every case in this process, without the engine.
* ``DIR/results.jsonl`` is the journal: a row per finished case, appended as it finishes. A
  sweep that stops (Ctrl-C, a lost scheduler) resumes from it when started again with the same
  spec and ``--out``: finished cases, failed ones included (``--retry-failed`` reruns those),
  are not run again. ``DIR/results.parquet`` and ``DIR/results.csv`` hold the table, written
  from the journal at the end (and when interrupted), and ``DIR/report.md`` with its figures
  (:mod:`visforce_bringup.sweep_report`).
* Every row carries ``rerun``, the command that replays that draw alone through the full ROS
  graph (``make demo SEED=… SWEEP=DIR/draws/<case>.yaml``: the draw's parameters as a ROS 2
  parameter file), and ``rerun_episode``, the in-process episode again (``--rerun``), which
  gives the row's numbers exactly.
* ``--study``: the spec's ``study`` section as an Optuna study (TPE, one objective per
  metric, each trial a batch of draws aggregated by mean or worst), stored in
  ``DIR/study.db`` (SQLite), so it resumes too; the report draws its Pareto front.

A failed case (an exception in a worker, a worker lost, a non-finite plant state) is a row
with ``status: failed``, its error, traceback and seed; it never stops the sweep.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from visforce_bringup.sweep_run import case_row, graph_params, run_case
from visforce_bringup.sweep_spec import Case, SpecError, SweepSpec, jsonable

JOURNAL = "results.jsonl"
META = "sweep.json"
ADDRESS_ENV = "DASK_SCHEDULER_ADDRESS"


# -- engines -------------------------------------------------------------------------------
class SerialEngine:
    """Every case in this process, in submission order (``--workers 0``; the reference the
    determinism test holds the clusters to)."""

    workers = 1
    description = "serial, in this process"

    def __init__(self, task: str) -> None:
        self.task = task
        self._queue: list[Case] = []

    def submit(self, case: Case) -> None:
        self._queue.append(case)

    @property
    def pending(self) -> int:
        return len(self._queue)

    def done(self) -> Iterator[tuple[Case, dict]]:
        while self._queue:
            case = self._queue.pop(0)
            yield case, run_case(self.task, case)

    def close(self) -> None:
        self._queue.clear()


class DaskEngine:
    """Cases as Dask tasks: a ``LocalCluster`` of ``workers`` processes, or the scheduler at
    ``address``. Results come back as they finish; a task that raises inside Dask (a lost
    worker, a cancelled future) becomes a failed row."""

    def __init__(
        self, task: str, workers: int, address: str | None, fn: Callable = run_case
    ) -> None:
        from distributed import Client, LocalCluster

        self.task, self.fn = task, fn
        self.cluster = None
        # each worker runs one episode at a time on one core: no nested BLAS threads
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        if address:
            self.client = Client(address, timeout="30s")
            self.description = f"Dask cluster at {address}"
        else:
            import dask

            # the workers' statistical profiler samples the running episode every 10 ms for a
            # dashboard this cluster does not serve: off (episodes 1.41-1.61 s against
            # 1.68-2.46 s with it, 8 draws on one worker, docs/PERFORMANCE.md)
            # and each worker holds only the case it runs (saturation 1.0 on one thread): a
            # case queued behind one that kills its worker would die with it, blamed, 4 times
            dask.config.set(
                {
                    "distributed.worker.profile.enabled": False,
                    "distributed.scheduler.worker-saturation": 1.0,
                }
            )
            # the worker processes start with SIGINT ignored (inherited through exec), so a
            # Ctrl-C reaches this process alone, which stops them in order
            main = threading.current_thread() is threading.main_thread()
            old_int = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:
                self.cluster = self._local(LocalCluster, workers)
            finally:
                if main:
                    signal.signal(signal.SIGINT, old_int)
            self.client = Client(self.cluster)
            self.description = f"Dask LocalCluster, {workers} worker processes on 127.0.0.1"
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))
        from distributed import as_completed

        self._ac = as_completed([], with_results=False)
        self._cases: dict[str, Case] = {}

    @staticmethod
    def _local(cls: Any, workers: int) -> Any:
        return cls(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",  # no fixed port: sweeps side by side
            silence_logs=logging.ERROR,
            memory_limit=0,
        )

    def submit(self, case: Case) -> None:
        fut = self.client.submit(self.fn, self.task, case, pure=False)
        self._cases[fut.key] = case
        self._ac.add(fut)

    @property
    def pending(self) -> int:
        return len(self._cases)

    def done(self) -> Iterator[tuple[Case, dict]]:
        while self._cases:
            fut = next(self._ac)
            case = self._cases.pop(fut.key)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker is a failed row
                row = case_row(case, exc)
            fut.release()
            yield case, row

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def make_engine(task: str, workers: int, address: str | None) -> SerialEngine | DaskEngine:
    if not address and workers == 0:
        return SerialEngine(task)
    return DaskEngine(task, workers, address)


# -- the journal ---------------------------------------------------------------------------
class Journal:
    """``DIR/results.jsonl``: one JSON row per finished case, flushed as it is written."""

    def __init__(self, out: Path) -> None:
        self.path = out / JOURNAL
        self.rows: dict[str, dict] = {}
        if self.path.is_file():
            for n, line in enumerate(self.path.read_text().splitlines(), 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a crash: run that case again
                    print(f"[sweep] {self.path}:{n}: unreadable row, ignored", file=sys.stderr)
                    continue
                self.rows[row["case_id"]] = row
        self._f = self.path.open("a", encoding="utf-8")
        if self.path.stat().st_size and not self.path.read_bytes().endswith(b"\n"):
            self._f.write("\n")  # a row cut by a crash stays a line of its own, not a prefix

    def add(self, row: dict) -> None:
        self.rows[row["case_id"]] = row
        self._f.write(json.dumps(jsonable(row), allow_nan=True) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def open_out(out: Path, spec: SweepSpec, fresh: bool) -> None:
    """Create ``out``, or check that its sweep is this spec's (resume); ``fresh`` starts over."""
    out.mkdir(parents=True, exist_ok=True)
    meta = out / META
    if fresh:
        for name in (JOURNAL, META, "study.db", "results.parquet", "results.csv"):
            (out / name).unlink(missing_ok=True)
    if meta.is_file():
        old = json.loads(meta.read_text())
        if old.get("digest") != spec.digest:
            raise SpecError(
                f"{out} holds the sweep of another spec (digest {old.get('digest')}, this one "
                f"{spec.digest}): use another --out, or --fresh to start it over"
            )
    else:
        meta.write_text(
            json.dumps({"name": spec.name, "task": spec.task, "digest": spec.digest}, indent=2)
            + "\n"
        )
    (out / "spec.yaml").write_text(spec.source)


# -- progress ------------------------------------------------------------------------------
class Progress:
    """Runs done, failures and the ETA: a tqdm bar on a terminal, a line every 10 % (and at
    least every 30 s) otherwise."""

    def __init__(self, total: int, initial: int, failed: int, label: str, bar: bool) -> None:
        self.total, self.n, self.failed, self.label = total, initial, failed, label
        self.t0, self.n0, self._last = time.monotonic(), initial, 0.0
        self._tqdm = None
        if bar and sys.stderr.isatty():
            from tqdm import tqdm

            self._tqdm = tqdm(total=total, initial=initial, unit="run", desc=label)
            self._tqdm.set_postfix(failed=failed)

    def update(self, row: dict) -> None:
        self.n += 1
        self.failed += row.get("status") != "ok"
        if self._tqdm is not None:
            self._tqdm.update(1)
            self._tqdm.set_postfix(failed=self.failed)
            return
        now = time.monotonic()
        step = max(1, self.total // 10)
        if self.n == self.total or self.n % step == 0 or now - self._last > 30.0:
            self._last = now
            rate = (self.n - self.n0) / max(now - self.t0, 1e-9)
            eta = (self.total - self.n) / rate if rate > 0 else math.inf
            print(
                f"[sweep] {self.label}: {self.n}/{self.total} runs, {self.failed} failed, "
                f"{now - self.t0:.0f} s, ETA {eta:.0f} s",
                flush=True,
            )

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()


# -- running -------------------------------------------------------------------------------
def run_cases(
    engine: Any,
    cases: Iterable[Case],
    journal: Journal,
    progress: Progress,
) -> None:
    """Run ``cases`` on ``engine``, at most twice its workers in flight, journalling each row
    as it finishes."""
    todo = list(cases)
    limit = 2 * max(1, engine.workers)
    while todo or engine.pending:
        while todo and engine.pending < limit:
            engine.submit(todo.pop(0))
        for _case, row in engine.done():
            journal.add(row)
            progress.update(row)
            break  # refill before waiting again


def monte_carlo(spec: SweepSpec, engine: Any, journal: Journal, draws: int, retry: bool,
                bar: bool) -> list[Case]:  # fmt: skip
    cases = spec.monte_carlo(draws)
    done = {k for k, r in journal.rows.items() if r["status"] == "ok" or not retry}
    todo = [c for c in cases if c.case_id not in done]
    failed = sum(
        1 for c in cases if c.case_id in done and journal.rows[c.case_id]["status"] != "ok"
    )
    if len(todo) < len(cases):
        print(
            f"[sweep] resuming: {len(cases) - len(todo)} of {len(cases)} runs already in the table"
        )
    progress = Progress(len(cases), len(cases) - len(todo), failed, spec.name, bar)
    try:
        run_cases(engine, todo, journal, progress)
    finally:
        progress.close()
    return cases


def study(spec: SweepSpec, engine: Any, journal: Journal, out: Path, trials: int | None,
          bar: bool) -> list[Case]:  # fmt: skip
    """The spec's Optuna study: ask a trial, run its batch of draws on the engine, tell the
    aggregated objectives; as many trials in flight as keep the workers busy."""
    import optuna
    from optuna.trial import TrialState

    st = spec.study
    if st is None:
        raise SpecError(f"{spec.name}: --study needs a `study` section in the spec")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{(out / 'study.db').resolve()}"
    ostudy = optuna.create_study(
        study_name=spec.name,
        storage=storage,
        load_if_exists=True,
        directions=["minimize"] * len(st.objectives),
        sampler=optuna.samplers.TPESampler(seed=st.sampler_seed),
    )
    for t in ostudy.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        ostudy.tell(t.number, state=TrialState.FAIL)  # cut by an interruption: asked again
    n_trials = st.trials if trials is None else trials
    finished = len(
        ostudy.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.FAIL))
    )
    remaining = max(0, n_trials - finished)
    if finished:
        print(f"[sweep] resuming the study: {finished} of {n_trials} trials already told")
    parallel = max(1, -(-engine.workers // st.draws_per_trial))
    progress = Progress(n_trials * st.draws_per_trial, finished * st.draws_per_trial, 0,
                        f"{spec.name} study", bar)  # fmt: skip
    batches: dict[int, dict[str, dict | None]] = {}
    handles: dict[int, Any] = {}
    all_cases: list[Case] = []
    asked = 0

    def ask() -> None:
        nonlocal asked
        trial = ostudy.ask()
        values = {name: _suggest(trial, name, sp) for name, sp in st.space.items()}
        cases = spec.trial_cases(trial.number, values)
        batches[trial.number] = {c.case_id: None for c in cases}
        handles[trial.number] = trial
        all_cases.extend(cases)
        for c in cases:
            engine.submit(c)
        asked += 1

    try:
        while asked < remaining and len(batches) < parallel:
            ask()
        while engine.pending:
            for case, row in engine.done():
                journal.add(row)
                progress.update(row)
                batch = batches[case.trial]
                batch[case.case_id] = row
                if all(r is not None for r in batch.values()):
                    _tell(ostudy, handles.pop(case.trial), list(batch.values()), st)
                    del batches[case.trial]
                    while asked < remaining and len(batches) < parallel:
                        ask()
                break
    finally:
        progress.close()
    return all_cases


def _suggest(trial: Any, name: str, sp: Any) -> Any:
    if sp.kind == "float":
        return trial.suggest_float(name, float(sp.args[0]), float(sp.args[1]), log=sp.log)
    if sp.kind == "int":
        return trial.suggest_int(name, int(sp.args[0]), int(sp.args[1]), log=sp.log)
    return trial.suggest_categorical(name, list(sp.args))


def aggregate(rows: list[dict], objectives: tuple[str, ...], how: str) -> list[float] | None:
    """A trial's objectives over its draws (mean or worst); None when a draw failed or a
    value is not finite."""
    out = []
    for k in objectives:
        vals = [r.get(k) for r in rows]
        if any(r.get("status") != "ok" for r in rows):
            return None
        if not all(isinstance(v, int | float) and math.isfinite(float(v)) for v in vals):
            return None
        vals = [float(v) for v in vals]
        out.append(max(vals) if how == "worst" else sum(vals) / len(vals))
    return out


def _tell(ostudy: Any, trial: Any, rows: list[dict], st: Any) -> None:
    from optuna.trial import TrialState

    values = aggregate(rows, st.objectives, st.aggregate)
    if values is None:
        ostudy.tell(trial, state=TrialState.FAIL)
    else:
        ostudy.tell(trial, values)


# -- the table -----------------------------------------------------------------------------
def rerun_commands(spec: SweepSpec, spec_path: str, out: Path, case: Case) -> tuple[str, str]:
    """(the full ROS graph, the in-process episode) commands that replay ``case`` alone; the
    graph's parameter file is written to ``out/draws/<case_id>.yaml``."""
    import yaml

    params, left = graph_params(spec.task, case)
    draw = out / "draws" / f"{case.case_id}.yaml"
    draw.parent.mkdir(parents=True, exist_ok=True)
    head = [
        f"# {spec.name}, {case.case_id}: noise seed {case.seed}",
        "# ROS 2 parameters of the draw, over config/ (make demo SEED=... SWEEP=this file)",
    ]
    if left:
        head.append("# not in the graph (the in-process episode's own): " + ", ".join(left))
    nested = {
        node: {"ros__parameters": _nest(sec["ros__parameters"])} for node, sec in params.items()
    }
    body = yaml.safe_dump(nested, sort_keys=False) if params else "{}\n"
    draw.write_text("\n".join(head) + "\n" + body)
    episode = f"visforce sweep {spec_path} --out {out} --rerun {case.case_id}"
    if spec.task == "constrained":
        return f"make demo SEED={case.seed} SWEEP={draw}", episode
    task = case.params.get("episode.task", "experiment")
    method = case.params.get("servo.method")
    graph = f"make demo-sipvs SWEEP={draw} TASKS={task}"
    if method:
        graph += f" METHODS={method}"
    return graph, episode


def _nest(flat: dict) -> dict:
    """{"lugre.Fc": v} -> {"lugre": {"Fc": v}}: a ROS 2 parameter file's nested form."""
    out: dict = {}
    for key, value in flat.items():
        *heads, last = key.split(".")
        d = out
        for h in heads:
            d = d.setdefault(h, {})
        d[last] = value
    return out


def write_table(spec: SweepSpec, spec_path: str, out: Path, cases: list[Case],
                journal: Journal) -> list[dict]:  # fmt: skip
    """``results.parquet`` and ``results.csv``: one row per case of this sweep, in case order
    (the spec's params as ``p:<name>`` columns; vectors and the metrics dict as JSON)."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = []
    pnames: list[str] = []
    for c in cases:
        r = journal.rows.get(c.case_id)
        if r is None:
            continue
        try:
            graph, episode = rerun_commands(spec, spec_path, out, c)
        except ValueError as exc:  # the draw is no valid configuration (its row failed so)
            graph = f"(none: {exc})"
            episode = f"visforce sweep {spec_path} --out {out} --rerun {c.case_id}"
        row = {k: v for k, v in r.items() if k not in ("params", "metrics", "traceback")}
        for name, value in r.get("params", {}).items():
            if name.endswith("#relative"):
                continue
            col = f"p:{name}"
            if col not in pnames:
                pnames.append(col)
            row[col] = json.dumps(value) if isinstance(value, list) else value
        row["rerun"], row["rerun_episode"] = graph, episode
        row["metrics_json"] = json.dumps(r.get("metrics", {}))
        row["traceback"] = r.get("traceback", "")
        rows.append(row)
    if not rows:
        return rows
    columns: list[str] = []
    for row in rows:
        for k in row:
            if k not in columns:
                columns.append(k)
    for row in rows:
        for k in columns:
            v = row.get(k)
            if isinstance(v, list | dict):
                row[k] = json.dumps(v)
    table = pa.Table.from_pylist([{k: _cell(row.get(k)) for k in columns} for row in rows])
    pq.write_table(table, out / "results.parquet")
    with (out / "results.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for row in rows:
            w.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    return rows


def _cell(v: Any) -> Any:
    """One column one type: numbers as floats (ints too, so a NaN or a missing value fits),
    text as text."""
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float):
        return float(v)
    return v


def read_table(path: str | Path) -> list[dict]:
    """The rows of a ``results.parquet`` (or ``.csv``) as dicts."""
    p = Path(path)
    if p.suffix == ".csv":
        import csv

        with p.open(encoding="utf-8") as f:
            return [
                {k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)
            ]  # fmt: skip
    import pyarrow.parquet as pq

    return pq.read_table(p).to_pylist()


def _number(v: str) -> Any:
    try:
        return float(v)
    except ValueError:
        return v


# -- the command ---------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="visforce sweep", description=__doc__.splitlines()[0])
    ap.add_argument("spec", help="the sweep spec (config/sweeps/*.yaml)")
    ap.add_argument("--draws", type=int, help="Monte Carlo draws (default: the spec's)")
    ap.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes of the local cluster (default: the cores, "
        f"{os.cpu_count()}); 0: every case in this process, without the engine",
    )
    ap.add_argument(
        "--address",
        default=os.environ.get(ADDRESS_ENV) or None,
        help=f"a Dask scheduler (tcp://host:8786) instead of a local cluster (${ADDRESS_ENV})",
    )
    ap.add_argument("--out", help="output directory (default: runs/sweeps/<spec name>[-study])")
    ap.add_argument("--study", action="store_true", help="run the spec's Optuna study")
    ap.add_argument("--trials", type=int, help="study trials (default: the spec's)")
    ap.add_argument("--fresh", action="store_true", help="start over: drop the table in --out")
    ap.add_argument("--retry-failed", action="store_true", help="rerun the failed rows")
    ap.add_argument("--rerun", metavar="CASE_ID", help="run one case in this process, print it")
    ap.add_argument("--no-progress", action="store_true", help="plain progress lines, no bar")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        spec = SweepSpec.load(args.spec)
        if args.draws is not None and not 1 <= args.draws <= 1_000_000:
            raise SpecError(f"--draws {args.draws}: expected 1 .. 1000000")
        if args.workers < 0:
            raise SpecError(f"--workers {args.workers}: expected >= 0")
        default = spec.name + ("-study" if args.study else "")
        out = Path(args.out or Path("runs") / "sweeps" / default)
        if args.rerun:
            return _rerun(spec, out, args.rerun, args.draws)
        open_out(out, spec, args.fresh)
    except SpecError as exc:
        print(f"[sweep] {exc}", file=sys.stderr)
        return 2
    journal = Journal(out)
    t0 = time.monotonic()
    engine = make_engine(spec.task, args.workers, args.address)
    print(f"[sweep] {spec.name} ({spec.task}) on {engine.description} -> {out}", flush=True)
    interrupted = False
    try:
        if args.study:
            study(spec, engine, journal, out, args.trials, not args.no_progress)
        else:
            monte_carlo(
                spec, engine, journal, args.draws or spec.draws, args.retry_failed,
                not args.no_progress,
            )  # fmt: skip
    except KeyboardInterrupt:
        interrupted = True
        print("\n[sweep] interrupted: the table holds what finished; run again to resume")
    finally:
        engine.close()
        journal.close()
    journal = Journal(out)  # read again: every row, this run's and earlier ones'
    journal.close()
    if args.study:  # every trial of the study, earlier invocations' too
        cases = sorted(
            (_case_of(r) for r in journal.rows.values() if r.get("trial") is not None),
            key=lambda c: c.case_id,
        )
    else:
        cases = spec.monte_carlo(args.draws or spec.draws)
    rows = write_table(spec, args.spec, out, cases, journal)
    from visforce_bringup.sweep_report import write_report

    report = write_report(spec, rows, out, study_db=out / "study.db" if args.study else None)
    ok = sum(r["status"] == "ok" for r in rows)
    print(
        f"[sweep] {len(rows)} runs ({ok} ok, {len(rows) - ok} failed) in "
        f"{time.monotonic() - t0:.0f} s -> {out / 'results.parquet'}, {report}"
    )
    return 130 if interrupted else 0


def _case_of(row: dict) -> Case:
    def opt(v: Any) -> int | None:
        return None if v is None or (isinstance(v, float) and math.isnan(v)) else int(v)

    return Case(row["case_id"], int(row["draw"]), int(row["seed"]), dict(row["params"]),
                opt(row.get("grid_point")), opt(row.get("trial")))  # fmt: skip


def _rerun(spec: SweepSpec, out: Path, case_id: str, draws: int | None) -> int:
    """One case again, in this process: from the table in ``out`` if it is there (a study's
    trial), else from the spec."""
    rows = Journal(out).rows if (out / JOURNAL).is_file() else {}
    if case_id in rows:
        case = _case_of(rows[case_id])
    else:
        by_id = {c.case_id: c for c in spec.monte_carlo(draws)}
        if case_id not in by_id:
            print(f"[sweep] {case_id}: no such case in {spec.name} or {out}", file=sys.stderr)
            return 2
        case = by_id[case_id]
    row = run_case(spec.task, case)
    print(json.dumps({k: v for k, v in row.items() if k != "metrics"}, indent=2, default=str))
    return 0 if row["status"] == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
