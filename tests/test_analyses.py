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
