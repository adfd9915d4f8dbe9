"""The command line: train, and refusals that leave no folder behind."""
import json

from esm_lite.cli import main


def test_cli_trains_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "cli"
    args = ["train", "--task", "fetch-reach", "--critic", "uvfa", "--goals", "her", "--steps", "100",
            "--seed", "2", "--cycles-per-epoch", "1", "--updates-per-cycle", "2", "--hidden", "16",
            "--out", str(out), "--no-progress"]
    assert main(args) == 0
    assert f"results in {out}" in capsys.readouterr().out
    assert json.loads((out / "config.json").read_text())["settings"]["seed"] == 2
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--task", "nope", "--out", str(tmp_path / "x")]) == 2
    assert "choose one of" in capsys.readouterr().err
    assert main(["train", "--steps", "0", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_cli_help_names_every_command(capsys):
    import pytest
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert all(cmd in text for cmd in ("train", "sweep", "report", "figure"))


def test_cli_says_when_the_last_epoch_ran_past_the_budget(tmp_path, capsys):
    """A cycle is 2 rollouts of 50 steps here: --steps 150 is spent mid-cycle, the epoch runs to 200."""
    base = ["train", "--task", "fetch-reach", "--cycles-per-epoch", "1", "--updates-per-cycle", "2", "--hidden", "16",
            "--no-progress"]
    assert main(base + ["--steps", "150", "--out", str(tmp_path / "past")]) == 0
    assert "finished: 2 epochs, 200 env steps (--steps 150: the last epoch ran to its end)" in capsys.readouterr().out
    assert main(base + ["--steps", "200", "--out", str(tmp_path / "exact")]) == 0
    assert "finished: 2 epochs, 200 env steps; last row" in capsys.readouterr().out
