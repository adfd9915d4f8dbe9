"""The sweep command: grids of runs on a local pool or on Ray, skip, resume, refusal, report."""
import csv
import json
from pathlib import Path

import pytest

from esm_lite.cli import build_parser, main
from esm_lite.config import TrainConfig
from esm_lite.runs import Run, invocation, read_progress
from esm_lite.sweep import held_share, parse_grid, plan, report, run_sweep, setting_name, summarize_run
from esm_lite.train import config_fields, train

# a few hundred steps of point-umaze: one epoch of 2 rollouts of up to 300 steps
TINY = dict(task="point-umaze", steps=400, cycles_per_epoch=1, updates_per_cycle=5, batch_size=32,
            hidden=16, layers=1, eval_every=0, updates_per_step=0.0)


def rows_without_wall_clock(path):
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in read_progress(path)]


def test_parse_grid_types_values_and_refuses_bad_keys():
    assert parse_grid(["polyak=0.99,0.995", "hidden=16", "critic=uvfa,successor"]) == {
        "polyak": [0.99, 0.995], "hidden": [16], "critic": ["uvfa", "successor"]}
    assert parse_grid(["layer-norm=0,1"]) == {"layer_norm": [0, 1]}
    with pytest.raises(ValueError, match="unknown setting 'polyac'.*known: .*polyak"):
        parse_grid(["polyac=0.9"])
    with pytest.raises(ValueError, match="'x' is not an int"):
        parse_grid(["hidden=16,x"])
    with pytest.raises(ValueError, match="KEY=V1,V2"):
        parse_grid(["hidden"])
    with pytest.raises(ValueError, match="--seeds"):
        parse_grid(["seed=1,2"])
    with pytest.raises(ValueError, match="given twice"):
        parse_grid(["hidden=16", "hidden=32"])


def test_plan_names_folders_and_refuses_impossible_values_before_work(tmp_path):
    jobs = plan(dict(TINY), parse_grid(["polyak=0.9,0.99"]), [0, 1], tmp_path / "s")
    names = sorted(str(j.out.relative_to(tmp_path / "s")) for j in jobs)
    assert all(n.startswith("uvfa-her_batch_size=32_") and "hidden=16" in n for n in names)
    assert sum("_polyak=0.9_" in n for n in names) == 2 and names[0].endswith("/seed0")
    assert len(names) == 4 and len(set(names)) == 4
    assert {j.config.seed for j in jobs} == {0, 1} and all(j.action == "start" for j in jobs)
    with pytest.raises(ValueError, match="--polyak must be < 1"):
        plan(dict(TINY), parse_grid(["polyak=0.9,1.0"]), [0], tmp_path / "bad")
    with pytest.raises(ValueError, match="both a fixed setting"):
        plan({**TINY, "hidden": 16}, parse_grid(["hidden=8,16"]), [0], tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    assert main(["sweep", "--task", "point-umaze", "--grid", "nonsense=1", "--out", str(tmp_path / "cli")]) == 2
    assert not (tmp_path / "cli").exists()


def test_setting_name_is_readable():
    config = TrainConfig.for_task("point-umaze", critic="successor", polyak=0.99)
    assert setting_name(config, {"polyak", "critic"}) == "successor-her_polyak=0.99"
    assert setting_name(config, {"task", "steps"}) == "point-umaze_successor-her"


@pytest.mark.parametrize("backend", ["local", pytest.param("ray", marks=pytest.mark.slow)])  # ray: starting it is slow
def test_tiny_sweep_runs_every_job_then_skips_them(tmp_path, backend):
    if backend == "ray":
        pytest.importorskip("ray")
    out = tmp_path / "sweep"
    jobs = plan(dict(TINY), parse_grid(["relabel_prob=0.5,0.8"]), [0, 1], out)
    assert run_sweep(jobs, backend, workers=2, progress_bar=False, log=lambda *_: None) == []
    for job in jobs:
        record = json.loads((job.out / "config.json").read_text())
        assert record["status"] == "finished" and record["settings"]["relabel_prob"] == job.config.relabel_prob
        assert record["sessions"][0]["command"] == invocation()  # the sweep's command, not a worker's
        assert read_progress(job.out / "progress.csv")[-1]["env_steps"] >= TINY["steps"]
    # the same seed and settings give the same rows as a plain train run
    alone = train(jobs[0].config, tmp_path / "alone", progress_bar=False)
    assert rows_without_wall_clock(alone.progress_path) == rows_without_wall_clock(jobs[0].out / "progress.csv")
    # a second invocation does no finished work again
    before = {j.out: (j.out / "progress.csv").stat().st_mtime_ns for j in jobs}
    again = plan(dict(TINY), parse_grid(["relabel_prob=0.5,0.8"]), [0, 1], out)
    assert [j.action for j in again] == ["skip"] * 4
    messages = []
    assert run_sweep(again, backend, workers=2, progress_bar=False, log=messages.append) == []
    assert "4 finished already" in messages[0]
    assert before == {j.out: (j.out / "progress.csv").stat().st_mtime_ns for j in jobs}


def test_interrupted_job_is_continued_to_the_uninterrupted_rows(tmp_path, interrupted_run, capsys):
    settings = {**TINY, "steps": 1500}
    out = tmp_path / "sweep"
    job = plan(dict(settings), {}, [0], out)[0]
    interrupted_run(job.config, job.out, epoch=2)
    assert job.action == "resume"
    # a stage below what the interrupted run holds (a staged campaign stopped past it): skipped, never cut back
    done = int(read_progress(job.out / "progress.csv")[-1]["env_steps"])
    smaller = plan({**settings, "steps": done - 1}, {}, [0], out)[0]
    assert smaller.action == "skip"
    with pytest.raises(ValueError, match=f"already holds {done:,} env steps, more than --steps {done - 1:,}"):
        train(smaller.config, smaller.out, resume=True, progress_bar=False)
    messages = []
    assert run_sweep([smaller], "local", workers=1, progress_bar=False, log=messages.append) == []
    assert "0 finished already, 1 interrupted past this --steps (left as they are)" in messages[0]
    flags = [a for k, v in {**TINY, "steps": done - 1}.items() if k != "task" for a in (f"--{k.replace('_', '-')}", str(v))]
    assert main(["sweep", "--task", "point-umaze", *flags, "--seeds", "0", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "0 of 1 runs finished in" in printed and "(1 left interrupted past this --steps)" in printed
    assert run_sweep([job], "local", workers=1, progress_bar=False, log=lambda *_: None) == []
    full = train(job.config, tmp_path / "full", progress_bar=False)
    assert rows_without_wall_clock(job.out / "progress.csv") == rows_without_wall_clock(full.progress_path)
    assert len(json.loads((job.out / "config.json").read_text())["sessions"]) == 2
    # a finished maze run may end past its own --steps: resumed with that budget, it is left as it is
    assert read_progress(job.out / "progress.csv")[-1]["env_steps"] > settings["steps"]
    train(job.config, job.out, resume=True, progress_bar=False)
    assert rows_without_wall_clock(job.out / "progress.csv") == rows_without_wall_clock(full.progress_path)


def test_existing_folder_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "sweep"
    job = plan(dict(TINY), {}, [0], out)[0]
    train(job.config, job.out, progress_bar=False)
    config = json.loads((job.out / "config.json").read_text())
    config["settings"]["batch_size"] = 64  # as if another command had made it
    (job.out / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="batch_size: 64 -> 32") as refused:
        plan(dict(TINY), {}, [0], out)
    # the advice is a train command that continues that run as it was made (a sweep's flags would rename it)
    command = str(refused.value).split("alone, use ")[1].split()
    assert command[:4] == ["python", "-m", "esm_lite", "train"]
    args = build_parser().parse_args(command[3:])
    settings = {f.name: getattr(args, f.name) for f in config_fields()}
    advised = TrainConfig.for_task(settings.pop("task"), **settings)
    assert args.resume and Path(args.out) == job.out and advised.batch_size == 64
    Run(job.out).check_can_start(advised, resume=True)  # accepted: the stored settings


def test_plan_refuses_to_continue_a_run_without_its_checkpoint(tmp_path):
    out = tmp_path / "sweep"
    job = plan(dict(TINY), {}, [0], out)[0]
    train(job.config, job.out, progress_bar=False)
    (job.out / "checkpoint.pt").unlink()
    assert plan(dict(TINY), {}, [0], out)[0].action == "skip"  # finished at this budget: drawn as it is
    with pytest.raises(ValueError, match="1 run\\(s\\) of this sweep hold progress but no checkpoint.pt.*seed0"):
        plan({**TINY, "steps": 800}, {}, [0], out)


def test_held_share_counts_evaluations_after_the_first_success():
    rows = [{"test_success": v, "env_steps": i} for i, v in enumerate([0.0, 0.9, 1.0, 0.5, 0.9])]
    assert held_share(rows) == pytest.approx(2 / 3)
    assert held_share(rows[:2]) is None
    assert held_share([{"test_success": 0.1, "env_steps": 1}]) is None


def test_report_table_and_summary_csv(tmp_path, capsys):
    out = tmp_path / "sweep"
    for job in plan(dict(TINY), parse_grid(["relabel_prob=0.5,0.8"]), [0, 1], out):
        train(job.config, job.out, progress_bar=False)
    table = report(out)
    assert "| uvfa-her_" in table and "relabel_prob=0.5" in table and "relabel_prob=0.8" in table
    assert table.count("| 2 (0,1) |") == 2
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["setting.relabel_prob"] for r in rows} == {"0.5", "0.8"}
    assert {"steps_to_0.5", "steps_to_0.9", "held_0.9", "final_test", "final_behavior", "wall_s"} <= set(rows[0])
    assert main(["report", str(out)]) == 0 and "summary.csv" in capsys.readouterr().out
    first = sorted(out.glob("*/seed0"))[0]
    full, cut = summarize_run(first), summarize_run(first, until=int(read_progress(first / "progress.csv")[-1]["env_steps"]) - 1)
    assert cut["evaluations"] == full["evaluations"] - 1 and cut["env_steps"] < full["env_steps"]
    assert main(["report", str(tmp_path / "nothing")]) == 2


def test_evaluate_writes_a_final_test_that_report_reads_and_that_goes_stale(tmp_path, capsys):
    from esm_lite.runs import Run
    from esm_lite.successor import load_run
    from esm_lite.tasks import get_task
    from esm_lite.train import final_test

    out = tmp_path / "sweep"
    (job,) = plan(dict(TINY), {}, [0], out)
    train(job.config, job.out, progress_bar=False)
    assert main(["evaluate", str(out), "--episodes", "3"]) == 0
    record = json.loads((job.out / "final_test.json").read_text())
    assert record["episodes"] == 3 and len(record["per_episode"]) == 3 and record["env_steps"] == Run(job.out).steps_done()
    assert record["success"] == pytest.approx(sum(record["per_episode"]) / 3)
    # the same goals and policy: the same outcome; 3 episodes are the first 3 of a longer test
    config, agent, _ = load_run(job.out)
    longer = final_test(get_task(config.task), agent, config.seed, episodes=5, pool_size=2)
    assert longer[:3].astype(int).tolist() == record["per_episode"] and len(longer) == 5
    summary = summarize_run(job.out)
    assert summary["final_fresh"] == record["success"] and summary["final_fresh_episodes"] == 3
    assert "1 of 1 runs" in report(out)
    # continued past its final test, the run's final_test.json no longer counts
    train(TrainConfig.for_task(**{**job.config.to_dict(), "steps": 800}), job.out, resume=True, progress_bar=False)
    assert Run(job.out).final_test() is None and summarize_run(job.out)["final_fresh"] is None
    (job.out / "checkpoint.pt").unlink()
    assert main(["evaluate", str(job.out)]) == 1 and "no checkpoint.pt" in capsys.readouterr().err
    assert main(["evaluate", str(job.out), "--episodes", "0"]) == 2
    with pytest.raises(ValueError, match="must be positive"):
        final_test(get_task(config.task), agent, config.seed, episodes=0)


def test_a_stopped_sweep_worker_records_where_its_checkpoint_stands(tmp_path):
    import multiprocessing as mp
    import time

    from esm_lite.sweep import run_job

    out = tmp_path / "run"
    config = TrainConfig.for_task(**{**TINY, "steps": 10_000_000})  # runs until stopped
    worker = mp.get_context("spawn").Process(target=run_job, args=(config, str(out), "test"))
    worker.start()
    deadline = time.monotonic() + 120
    while not (out / "progress.csv").exists() or len(read_progress(out / "progress.csv")) < 1:
        assert worker.is_alive() and time.monotonic() < deadline, "the worker did not write an epoch"
        time.sleep(0.2)
    worker.terminate()  # what the pool does on Ctrl-C or `kill`
    worker.join(60)
    record = json.loads((out / "config.json").read_text())
    assert record["status"].startswith("interrupted; the checkpoint holds"), record["status"]
    assert record["wall_s"] > 0 and (out / "checkpoint.pt").exists()
