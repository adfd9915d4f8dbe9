"""esm_lite.analyses (python -m esm_lite report FOLDER --analysis NAME): the tables read from stored runs."""
import pytest

from esm_lite.analyses import ANALYSES, analyse, task_of
from esm_lite.cli import main
from esm_lite.figures import DATA

SMAZE, PUSH = DATA / "fig2" / "point-smaze", DATA / "fig2" / "fetch-push"


def test_the_method_table_has_a_row_per_method_of_the_folder():
    table = analyse("methods", SMAZE)
    assert "budget 30,000 env steps per run" in table
    for label in ("HER (UVFA)", "ACHIEVED (UVFA)", "OMEGA (UVFA)", "ESM (successor)"):
        row = next(line for line in table.splitlines() if line.startswith(label))
        assert row.split()[2] == "10" and "last test per seed:" in row
    assert "HER (UVFA)" not in analyse("methods", SMAZE, methods=["successor-esm"])


def test_collapse_moved_and_the_checkpoint_analyses_read_the_stored_runs():
    assert task_of(SMAZE) == "point-smaze"
    collapse = analyse("collapse", SMAZE).splitlines()
    assert collapse[0].startswith("point-smaze: behaviour goals") and len(collapse) == 2 + 10
    moved = analyse("moved", PUSH, ["successor-her", "successor-omega"], window=40_000, until=80_000)
    assert "0-40k" in moved and "40-80k" in moved and "successor-omega" in moved
    # psi and where-u need the checkpoints, which are not committed: they say so per run
    assert "no checkpoint here" in analyse("psi", SMAZE).splitlines()[2]


def test_an_unknown_analysis_or_folder_is_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="choose one of: " + ", ".join(ANALYSES)):
        analyse("nonsense", SMAZE)
    assert main(["report", str(tmp_path / "none"), "--analysis", "methods"]) == 2
    assert "no folder" in capsys.readouterr().err
    assert main(["report", str(SMAZE), "--analysis", "collapse", "--methods", "successor-esm"]) == 0
    assert "successor-esm    seed9" in capsys.readouterr().out


def test_where_test_replays_the_last_evaluation_of_a_maze_run(tmp_path):
    from esm_lite.config import TrainConfig
    from esm_lite.runs import read_progress
    from esm_lite.train import train

    config = TrainConfig.for_task("point-umaze", steps=600, cycles_per_epoch=1, updates_per_cycle=5, updates_per_step=0.0,
                                  eval_every=0, batch_size=32, hidden=16, layers=1)
    run = train(config, tmp_path / "uvfa-her" / "seed0", progress_bar=False)
    head, cells = analyse("where-test", run.dir).splitlines()
    last = read_progress(run.progress_path)[-1]
    assert f"test success {last['test_success']:.1f}" in head  # the checkpoint is the policy the last evaluation saw
    ends = cells.split("(the goal is 6)")[1].split()
    assert len(ends) == 10 and all(0 <= int(e.split(":")[1]) <= 6 for e in ends)
    assert analyse("where-test", tmp_path).splitlines()[0] == head  # every METHOD/seedK run under a folder


def test_the_seed_table_reads_each_seed_of_the_matched_fig3():
    table = analyse("seeds", DATA / "fig3-matched" / "fetch-push").splitlines()
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): line for line in table[2:]}
    assert len(rows) == 9  # the successor critic seeds 0-2 (3-5 are the push default's), UVFA seeds 0-5
    successor = rows[("successor-her_successor_batches=1", "0")]
    cells = [c.strip() for c in successor.split("|")[1:-1]]
    # the stored seed 0: 150k env steps, best 1.0, first 0.5 at 71,000, first 0.9 at 82,000, fresh resets 0.95
    assert cells[2:] == ["150,000", "1.0", "71,000", "82,000", "0.95"]
    uvfa = [c.strip() for c in rows[("uvfa-her_clip_uvfa=1", "1")].split("|")[1:-1]]
    assert uvfa[4:6] == ["-", "-"]  # never reached 0.5 or 0.9


def write_heldout_runs(root, method, last_tests, steps=30_000, status="finished", first_seed=10):
    """Maze runs of one method under root/METHOD/seedK/ whose last evaluation is ``last_tests[i]``."""
    import csv
    import json

    from esm_lite.runs import COLUMNS
    for i, last in enumerate(last_tests):
        folder = root / method / f"seed{first_seed + i}"
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(json.dumps({"status": status, "settings": {
            "task": "point-smaze", "steps": steps, "noise_beta": 1.0, "seed": first_seed + i}}))
        with open(folder / "progress.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            for epoch, (at, value) in enumerate([(steps // 2, 1.0 - last), (steps, last)], 1):
                writer.writerow({c: 0 for c in COLUMNS} | {"epoch": epoch, "env_steps": at, "test_success": value})


@pytest.mark.parametrize("esm, her, verdict", [
    ([1.0] * 8 + [0.0] * 2, [1.0] + [0.0] * 9, "supported"),
    ([0.9] + [0.0] * 9, [1.0] * 8 + [0.8] * 2, "contradicted"),
    ([1.0] * 4 + [0.0] * 6, [1.0] * 3 + [0.89] * 7, "not separated at 10 seeds"),
])
def test_the_held_out_rule_counts_last_evaluations_and_judges_by_fishers_test(tmp_path, esm, her, verdict):
    from esm_lite.analyses import heldout_verdict
    write_heldout_runs(tmp_path, "successor-esm", esm)
    write_heldout_runs(tmp_path, "successor-her", her)
    result = heldout_verdict(tmp_path)
    assert result["verdict"] == verdict and not result["waiting"]
    assert result["successor-esm"]["success"] == sum(v >= 0.9 for v in esm)  # the last evaluation, not the best
    assert result["successor-esm"]["seeds"] == list(range(10, 20))
    assert (result["p"] < 0.05) == (verdict != "not separated at 10 seeds")


def test_the_held_out_rule_gives_no_verdict_until_both_methods_hold_every_seed_at_the_budget(tmp_path):
    from esm_lite.analyses import heldout_verdict
    from esm_lite.figures import fig2_heldout
    write_heldout_runs(tmp_path / "fig2" / "point-smaze-heldout", "successor-her", [1.0] * 10)
    esm = tmp_path / "fig2" / "point-smaze-heldout"
    write_heldout_runs(esm, "successor-esm", [0.0] * 8)                     # seeds 10-17
    write_heldout_runs(esm, "successor-esm", [0.0], status="running", first_seed=18)
    result = heldout_verdict(esm)
    assert result["verdict"] is None and result["successor-esm"]["seeds"] == list(range(10, 18))
    assert result["waiting"] == ["successor-esm/seed18 (running or stopped)", "successor-esm/seed19 (not started)"]
    assert "no verdict yet: waiting for successor-esm/seed18" in analyse("heldout", esm)
    title = fig2_heldout(data=tmp_path).axes[0].get_title()
    assert "ESM (successor) 0/8" in title and "no verdict: the rule needs every seed" in title
    write_heldout_runs(esm, "successor-esm", [0.0], first_seed=19)
    (esm / "successor-esm" / "seed18" / "config.json").write_text(
        (esm / "successor-esm" / "seed18" / "config.json").read_text().replace("running", "finished"))
    assert heldout_verdict(esm)["verdict"] == "contradicted"
    assert "the paper's claim contradicted" in fig2_heldout(data=tmp_path).axes[0].get_title()
    with pytest.raises(FileNotFoundError, match="plan part 2"):
        heldout_verdict(tmp_path / "none")
