"""python -m esm_lite reproduce: a figure's runs again from their stored settings, the plan and its
cost before anything starts, continuing where it stopped, and the numbers beside the stored ones."""
import json
import shutil

import pytest

from esm_lite import reproduce as R
from esm_lite.cli import main
from esm_lite.config import TrainConfig
from esm_lite.figures import FIGURES
from esm_lite.runs import read_progress
from esm_lite.train import train

# stored runs of a few hundred fetch-reach steps, where the critics figure reads them
TINY = dict(task="fetch-reach", cycles_per_epoch=1, updates_per_cycle=5, batch_size=32, hidden=16, layers=1)
FOLDER = "benchmarks/critics/fetch-reach"
STORED = {("uvfa-her", 0): dict(steps=300), ("uvfa-her", 1): dict(steps=300),
          ("uvfa-her_clip_uvfa=1", 0): dict(steps=200, clip_uvfa=1)}


def rows_without_wall_clock(path):
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in read_progress(path)]


@pytest.fixture(scope="module")
def stored_data(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    for (setting, seed), extra in STORED.items():
        train(TrainConfig.for_task(**{**TINY, **extra, "seed": seed}), data / FOLDER / setting / f"seed{seed}",
              progress_bar=False)
    return data


@pytest.fixture
def data(stored_data, tmp_path):
    """A copy of the stored runs (a test may add to it)."""
    shutil.copytree(stored_data, tmp_path / "data")
    return tmp_path / "data"


def test_every_figure_of_the_registry_can_be_reproduced_from_the_stored_runs():
    assert set(FIGURES) <= set(R.REPRODUCTIONS), "a figure without a reproduction"
    assert R.names() == [*FIGURES, "tabular"]
    for name in FIGURES:
        reproduction = R.get(name)
        full, quick = (R.jobs(reproduction, scale, "/nowhere") for scale in ("full", "quick"))
        assert full and quick and len(quick) <= len(full)
        # the full scale is the stored runs: each job's settings, seed and budget are its stored run's
        for job in full:
            stored = R.Run(R.DATA / job.out.relative_to("/nowhere"))
            assert stored.exists()
            assert job.config.to_dict() == {**stored.stored_config().to_dict(), "steps": R.stored_budget(stored)}
        # the quick scale says on the figure how it differs, and costs less
        assert reproduction.quick.note.startswith("quick: ")
        costs = [R.cost(jobs, R.Path("/nowhere"), R.DATA, 2)[0] for jobs in (quick, full)]
        assert costs[0].core_s <= costs[1].core_s
        if name not in R.OVER_QUICK_BOUND:
            assert costs[0].wall_s <= R.QUICK_WALL_S, f"{name}: the quick scale takes {costs[0].wall_s / 60:.0f} min"


def test_a_reproduction_reruns_the_stored_runs_draws_the_figure_and_agrees_with_them(data, tmp_path):
    out = tmp_path / "out"
    messages = []
    table = R.reproduce("critics", "full", out, data, workers=2, progress_bar=False, log=messages.append)
    for (setting, seed) in STORED:
        run = out / FOLDER / setting / f"seed{seed}"
        assert rows_without_wall_clock(run / "progress.csv") == rows_without_wall_clock(
            data / FOLDER / setting / f"seed{seed}" / "progress.csv")  # the same seed gives the same rows
        assert json.loads((run / "config.json").read_text())["status"] == "finished"
    assert (out / "critics-full.png").stat().st_size > 0
    assert "3 to start" in messages[0]
    # reproduced beside stored: the same numbers in both columns of every setting
    lines = [line.split(" | ") for line in table.splitlines() if line.startswith(f"| {FOLDER}")]
    assert [line[0] for line in lines] == [f"| {FOLDER}/uvfa-her", f"| {FOLDER}/uvfa-her_clip_uvfa=1"]
    for line in lines:
        assert line[2] == line[3] and line[4] == line[5] and line[6] == line[7].rstrip(" |")
    assert lines[0][1] == "0 1" and lines[0][2].endswith("/2")


def test_a_cut_of_the_runs_is_said_on_the_figure_and_added_seeds_take_their_settings(data, tmp_path):
    reproduction = R.get("critics")
    tiny = R.Scale(seeds=(0,), steps=100, folders=(f"{FOLDER}/uvfa-her",), note="quick: seed 0, 100 env steps")
    jobs = R.jobs(reproduction, tiny, tmp_path / "out", data, seeds=(5,))
    assert [(j.config.seed, j.config.steps, j.out.name) for j in jobs] == [(0, 100, "seed0"), (5, 100, "seed5")]
    assert jobs[1].config.to_dict() == {**jobs[0].config.to_dict(), "seed": 5}
    assert R.reproduce("critics", tiny, tmp_path / "out", data, workers=1, progress_bar=False, log=lambda *_: None)
    fig = R.figure(reproduction, tiny, tmp_path / "out", "custom")
    assert any("quick: seed 0, 100 env steps" in t.get_text() for t in fig.texts)
    assert read_progress(tmp_path / "out" / FOLDER / "uvfa-her" / "seed0" / "progress.csv")[-1]["env_steps"] == 100


def test_the_plan_prints_runs_and_cost_and_starts_nothing(data, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "critics", "--plan", "--data", str(data), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert not out.exists()
    assert f"| {FOLDER}/uvfa-her | fetch-reach, uvfa, her | 0 1 | 300 | 2 start |" in printed
    assert "clip_uvfa=1" in printed and "core-hours" in printed and "nothing started (--plan)" in printed
    # the cost is the stored runs' own: their wall-clock per env step times the env steps
    rows = read_progress(data / FOLDER / "uvfa-her" / "seed0" / "progress.csv")
    assert R.ms_per_step(data / FOLDER / "uvfa-her_clip_uvfa=1") == pytest.approx(
        read_progress(data / FOLDER / "uvfa-her_clip_uvfa=1" / "seed0" / "progress.csv")[-1]["wall_s"] / 200 * 1e3)
    assert rows[-1]["env_steps"] == 300


def test_an_interrupted_reproduction_continues_and_redoes_no_finished_run(data, tmp_path, interrupted_run):
    out = tmp_path / "out"
    reproduction = R.get("critics")
    first = R.Scale(seeds=(0,))  # part of it: seed 0 of every setting
    assert R.reproduce("critics", first, out, data, workers=1, progress_bar=False, log=lambda *_: None)
    done = {j.out: (j.out / "progress.csv").stat().st_mtime_ns for j in R.jobs(reproduction, first, out, data)}
    seed1 = next(j for j in R.jobs(reproduction, "full", out, data) if j.config.seed == 1)
    interrupted_run(seed1.config, seed1.out, epoch=2)  # and seed 1 stopped after its first epoch
    assert [j.action for j in R.jobs(reproduction, "full", out, data)] == ["skip", "skip", "resume"]
    assert "1 start" not in R.plan_text("critics", "full", out, data) and "1 resume" in R.plan_text("critics", "full", out, data)
    messages = []
    R.reproduce("critics", "full", out, data, workers=1, progress_bar=False, log=messages.append)
    assert "0 to start, 1 to continue, 2 finished already" in messages[0]
    assert done == {path: (path / "progress.csv").stat().st_mtime_ns for path in done}
    assert rows_without_wall_clock(seed1.out / "progress.csv") == rows_without_wall_clock(
        data / FOLDER / "uvfa-her" / "seed1" / "progress.csv")
    assert len(json.loads((seed1.out / "config.json").read_text())["sessions"]) == 2


def test_reproducing_into_the_stored_folder_itself_redoes_nothing_even_a_stopped_run(data, capsys):
    stopped = data / FOLDER / "uvfa-her" / "seed1"  # stopped by hand at its last epoch, its checkpoint not committed
    record = json.loads((stopped / "config.json").read_text())
    (stopped / "config.json").write_text(json.dumps({**record, "status": "interrupted (stopped by hand)"}))
    (stopped / "checkpoint.pt").unlink()
    before = {p: p.stat().st_mtime_ns for p in data.rglob("progress.csv")}
    assert [j.action for j in R.jobs(R.get("critics"), "full", data, data)] == ["skip"] * 3
    assert main(["reproduce", "critics", "--data", str(data), "--out", str(data), "--no-progress"]) == 0
    assert before == {p: p.stat().st_mtime_ns for p in data.rglob("progress.csv")}
    assert "0 to start, 0 to continue, 2 finished already, 1 interrupted" in capsys.readouterr().out


def test_an_unknown_name_is_refused_with_the_names(capsys):
    assert main(["reproduce", "fig99", "--plan"]) == 2
    err = capsys.readouterr().err
    assert "unknown reproduction 'fig99'" in err and all(name in err for name in FIGURES) and "tabular" in err
    with pytest.raises(ValueError, match="--scale must be full or quick"):
        R.scale_of(R.get("fig2"), "medium")


def test_the_list_names_every_reproduction_and_both_costs(capsys):
    assert main(["reproduce", "--list"]) == 0
    printed = capsys.readouterr().out
    for name in R.names():
        row = next(line for line in printed.splitlines() if line.startswith(f"| {name} |"))
        assert row.count("runs") >= 2 and ("core-h" in row or name == "tabular")


def test_the_tabular_comparison_is_kept_per_run_and_not_run_twice(tmp_path):
    messages = []
    one = R.Scale(seeds=(0,), note="quick: seed 0")
    table = R.reproduce("tabular", one, tmp_path, log=messages.append)
    assert "4 runs made" in messages[0] and "| esm | 1 |" in table
    assert (tmp_path / "tabular-custom.png").exists()
    R.reproduce("tabular", one, tmp_path, log=messages.append)
    assert "0 runs made, 4 found" in messages[2]


def test_rows_are_read_to_the_epoch_that_reaches_the_budget_and_jobs_fill_free_slots():
    rows = [{"env_steps": s} for s in (90, 180, 260, 350)]
    assert R.read_to(rows, 180) == rows[:2] and R.read_to(rows, 200) == rows[:3] and R.read_to(rows, 999) == rows
    assert R.wall_clock([10, 10, 10], 2) == 20 and R.wall_clock([30, 10, 10, 10], 2) == 30


def test_the_rates_are_the_stored_runs_wall_clock_per_env_step(data, capsys):
    assert main(["reproduce", "--rates", "--data", str(data)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| fetch-reach | uvfa |"))
    rates = [read_progress(p)[-1]["wall_s"] / read_progress(p)[-1]["env_steps"] * 1e3 for p in data.rglob("progress.csv")]
    assert row.split(" | ")[2] == "3" and row.split(" | ")[3] == f"{sorted(rates)[1]:.1f}"
