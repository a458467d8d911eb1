"""`visforce sweep` on the Dask engine (visforce_bringup.sweep): the same draws give the same
metrics serially, on 1 and on 2 local workers; a failure is a row, never the end of the sweep;
an interrupted sweep resumes from its table; a study runs on the cluster and resumes."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from visforce_bringup.sweep import Journal, main, read_table
from visforce_bringup.sweep_run import same_metrics

pytestmark = pytest.mark.unit

SMALL = """
sweep:
  name: small
  task: constrained
  draws: 3
  seed: 11
  fixed:
    episode.duration_s: {duration}
  parameters:
    estimate.l1: {{uniform: [-0.1, 0.1]}}
    estimate.theta: {{uniform: [-0.1, 0.1]}}
    sim.payload_kg: {{uniform: [{payload_lo}, 0.2]}}
    sim.lugre.Fc: {{uniform: [0.85, 1.15], relative: true}}
    sim.wall_v_px: {{uniform: [135.8, 136.2]}}
  study:
    trials: 2
    draws_per_trial: 2
    aggregate: worst
    objectives: [image_rms_error_px, image_max_error_px]
    space:
      controller.alpha: {{float: [3.0, 6.0], log: true}}
"""


def _spec(tmp_path: Path, duration: float = 1.0, payload_lo: float = 0.0) -> Path:
    p = tmp_path / "small.yaml"
    p.write_text(SMALL.format(duration=duration, payload_lo=payload_lo))
    return p


@pytest.mark.timeout(300)
def test_serial_one_worker_and_two_workers_give_identical_metrics(tmp_path):
    """The determinism the issue asks of a 40-draw sweep, on 3 draws that reach the wall
    (5.5 s: the approach ends in contact) through the command's own code."""
    spec = _spec(tmp_path, duration=5.5)
    tables = {}
    for workers in (0, 1, 2):
        out = tmp_path / f"w{workers}"
        assert (
            main([str(spec), "--workers", str(workers), "--out", str(out), "--no-progress"]) == 0
        )
        tables[workers] = Journal(out).rows
    serial = tables[0]
    assert len(serial) == 3 and all(r["status"] == "ok" for r in serial.values())
    assert any(
        r["metrics"]["first_contact_s"] == r["metrics"]["first_contact_s"] for r in serial.values()
    )  # fmt: skip  (some draw touched the wall)
    for workers in (1, 2):
        assert tables[workers].keys() == serial.keys()
        for k in serial:
            assert same_metrics(serial[k], tables[workers][k]), (workers, k)
    for workers in (1, 2):  # the cases ran in the workers, not in this process
        assert all(r["worker"].split(":")[1] != str(os.getpid()) for r in tables[workers].values())


@pytest.mark.timeout(300)
def test_failed_runs_are_rows_and_the_sweep_goes_on(tmp_path):
    spec = _spec(tmp_path, duration=0.2, payload_lo=-0.4)  # a negative payload is refused
    out = tmp_path / "out"
    assert (
        main([str(spec), "--workers", "2", "--draws", "6", "--out", str(out), "--no-progress"])
        == 0
    )
    rows = read_table(out / "results.parquet")
    assert len(rows) == 6
    failed = [r for r in rows if r["status"] == "failed"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert failed and ok
    for r in failed:
        assert "payload_kg" in r["error"] and "Traceback" in r["traceback"]
        assert r["seed"] >= 1 and r["rerun"].startswith("(none: payload_kg")
        assert r["rerun_episode"].endswith(f"--rerun {r['case_id']}")
    for r in ok:
        assert (
            r["rerun"] == f"make demo SEED={int(r['seed'])} SWEEP={out}/draws/{r['case_id']}.yaml"
        )
    report = (out / "report.md").read_text()
    assert "## Failed runs" in report and f"{len(ok)} ok, {len(failed)} failed" in report
    csv_rows = read_table(out / "results.csv")
    assert [r["case_id"] for r in csv_rows] == [r["case_id"] for r in rows]


@pytest.mark.timeout(300)
def test_an_interrupted_sweep_resumes_from_its_table(tmp_path, capsys):
    spec = _spec(tmp_path, duration=0.2)
    out = tmp_path / "out"
    assert (
        main([str(spec), "--workers", "0", "--draws", "2", "--out", str(out), "--no-progress"])
        == 0
    )
    journal = out / "results.jsonl"
    lines = journal.read_text().splitlines()
    assert len(lines) == 2
    journal.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])  # cut by a crash
    capsys.readouterr()
    assert (
        main([str(spec), "--workers", "0", "--draws", "4", "--out", str(out), "--no-progress"])
        == 0
    )
    said = capsys.readouterr()
    assert "resuming: 1 of 4 runs already in the table" in said.out
    rows = Journal(out).rows
    assert sorted(rows) == ["d0000", "d0001", "d0002", "d0003"]
    first = json.loads(lines[0])
    assert rows["d0000"]["wall_s"] == first["wall_s"]  # not run again
    # another spec never mixes into this table
    other = tmp_path / "other.yaml"
    other.write_text(spec.read_text().replace("seed: 11", "seed: 12"))
    assert main([str(other), "--workers", "0", "--out", str(out), "--no-progress"]) == 2
    assert "holds the sweep of another spec" in capsys.readouterr().err


@pytest.mark.timeout(300)
def test_a_study_runs_on_the_cluster_and_resumes(tmp_path):
    import optuna

    spec = _spec(tmp_path, duration=0.6)
    out = tmp_path / "study"
    args = [str(spec), "--study", "--workers", "2", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    db = f"sqlite:///{out / 'study.db'}"
    st = optuna.load_study(study_name="small", storage=db)
    done = [t for t in st.trials if t.state.name == "COMPLETE"]
    assert len(done) == 2 and all(len(t.values) == 2 for t in done)
    rows = Journal(out).rows
    assert sorted(rows) == ["t0000-d0000", "t0000-d0001", "t0001-d0000", "t0001-d0001"]
    # the trial's values are the worst over its two draws
    t0 = [r for k, r in rows.items() if k.startswith("t0000")]
    assert done[0].values[0] == max(r["image_rms_error_px"] for r in t0)
    assert (out / "fig_pareto.png").is_file() and "## The study" in (out / "report.md").read_text()
    assert main([*args, "--trials", "3"]) == 0
    st = optuna.load_study(study_name="small", storage=db)
    assert len([t for t in st.trials if t.state.name == "COMPLETE"]) == 3
    assert len(Journal(out).rows) == 6


def test_rerun_gives_the_rows_numbers(tmp_path, capsys):
    spec = _spec(tmp_path, duration=0.3)
    out = tmp_path / "out"
    assert (
        main([str(spec), "--workers", "0", "--draws", "2", "--out", str(out), "--no-progress"])
        == 0
    )
    row = Journal(out).rows["d0001"]
    capsys.readouterr()
    assert main([str(spec), "--out", str(out), "--rerun", "d0001"]) == 0
    again = json.loads(capsys.readouterr().out)
    for k in ("image_rms_error_px", "image_max_error_px", "separations"):
        assert again[k] == row[k]
    assert row["case_id"] in (out / "draws" / "d0001.yaml").read_text()


def _dies_on_draw_1(task: str, case):
    import os

    if case.draw == 1:
        os._exit(3)  # the worker process dies under the task
    return {"case_id": case.case_id, "status": "ok", "draw": case.draw}


@pytest.mark.timeout(300)
def test_a_worker_that_dies_is_a_failed_row_and_the_others_finish(tmp_path):
    import dask
    import distributed  # noqa: F401 - its config defaults first

    from visforce_bringup.sweep import DaskEngine
    from visforce_bringup.sweep_spec import SweepSpec

    spec = SweepSpec.from_yaml(_spec(tmp_path).read_text())
    # Dask's default: a task whose worker dies is retried on another (3 times), so a task
    # that merely shared the dying worker still finishes; the one that kills it fails
    assert dask.config.get("distributed.scheduler.allowed-failures") == 3
    eng = DaskEngine("constrained", 2, None, fn=_dies_on_draw_1)
    try:
        for c in spec.monte_carlo(4):
            eng.submit(c)
        rows = {case.case_id: row for case, row in eng.done()}
    finally:
        eng.close()
    assert sorted(rows) == ["d0000", "d0001", "d0002", "d0003"]
    assert rows["d0001"]["status"] == "failed" and "KilledWorker" in rows["d0001"]["error"]
    assert rows["d0001"]["seed"] == spec.draw(1).seed and rows["d0001"]["traceback"]
    errors = {k: r.get("error") for k, r in rows.items()}
    assert all(rows[k]["status"] == "ok" for k in ("d0000", "d0002", "d0003")), errors


def test_visforce_sweep_is_the_bringup_runner():
    """`visforce sweep` runs visforce_bringup's executable through the ament index."""
    import subprocess

    out = subprocess.run(
        ["visforce", "sweep", "--help"], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: visforce sweep [-h] [--draws DRAWS]")
    assert "--address" in out.stdout and "DASK_SCHEDULER_ADDRESS" in out.stdout
