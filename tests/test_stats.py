"""Intervals of the results pages (esm_lite.stats): the bootstrap interval of the median, and the
page tables made from run folders."""
import csv
import json

import numpy as np
import pytest

from esm_lite.cli import main
from esm_lite.runs import COLUMNS
from esm_lite.stats import (fisher_lines, group_runs, median_interval, results_table, seeds_text, setup_table,
                            steps_cell, value_cell)


def test_median_interval_of_known_values_contains_the_median():
    values = [1.0, 2.0, 3.0, 4.0, 100.0]
    m, low, high = median_interval(values)
    assert m == 3.0
    assert low <= m <= high
    assert 1.0 <= low and high <= 100.0  # the median of resamples stays inside the data
    assert median_interval(values) == (m, low, high)  # seeded: the same interval every time
    m_bca, low_bca, high_bca = median_interval(np.arange(20.0), method="BCa")
    assert m_bca == 9.5 and low_bca <= 9.5 <= high_bca and high_bca - low_bca < 19


def test_median_interval_of_equal_values_is_that_value():
    assert median_interval([0.9, 0.9, 0.9]) == (0.9, 0.9, 0.9)


def test_median_interval_refuses_bad_input():
    with pytest.raises(ValueError, match="at least 2 values"):
        median_interval([1.0])
    with pytest.raises(ValueError, match="at least 2 values"):
        median_interval([])
    with pytest.raises(ValueError, match="finite"):
        median_interval([1.0, float("inf")])
    with pytest.raises(ValueError, match="between 0 and 1"):
        median_interval([1.0, 2.0], level=95)


def test_cells_show_censored_steps_past_the_budget():
    assert steps_cell([None, None, None], 30_000) == "> 30,000"
    cell = steps_cell([10_000, 20_000, None], 30_000)
    assert cell.startswith("20,000 [") and cell.endswith("> 30,000]")
    assert steps_cell([5_000], 30_000) == "5,000 (1 seed)"
    assert value_cell([0.5, 0.5]) == "0.50 [0.50, 0.50]"
    assert value_cell([None]) == "-"
    assert seeds_text([2, 0, 1]) == "0-2" and seeds_text([0, 3, 7]) == "0, 3, 7"


def write_run(folder, seed, successes, critic="uvfa", fresh=None, **settings):
    folder.mkdir(parents=True)
    all_settings = {"task": "fetch-push", "critic": critic, "goals": "her", "seed": seed, "steps": 1000 * len(successes),
                    "batch_size": 256, "hidden": 256, "layers": 3, **settings}
    (folder / "config.json").write_text(json.dumps({"seed": seed, "status": "finished", "settings": all_settings}))
    with open(folder / "progress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for i, s in enumerate(successes, 1):
            writer.writerow({c: 0 for c in COLUMNS} | {"epoch": i, "env_steps": 1000 * i, "updates": 400 * i,
                                                        "test_success": s, "wall_s": 10.0 * i})
    if fresh is not None:
        (folder / "final_test.json").write_text(json.dumps({"env_steps": 1000 * len(successes), "episodes": 100,
                                                            "success": fresh}))


def test_tables_from_run_folders_pool_seeds_across_folders(tmp_path):
    write_run(tmp_path / "a" / "uvfa-her" / "seed0", 0, [0.0, 0.6, 1.0], fresh=0.9)
    write_run(tmp_path / "a" / "uvfa-her" / "seed1", 1, [0.0, 0.0, 0.5], fresh=0.4)
    write_run(tmp_path / "b" / "default" / "seed2", 2, [0.0, 0.9, 0.9], fresh=0.8)
    apart = group_runs([tmp_path / "a", tmp_path / "b"])
    assert sorted(apart) == ["uvfa-her", "uvfa-her (default)"]
    pooled = group_runs([tmp_path / "a", tmp_path / "b"], pool=True)
    assert list(pooled) == ["uvfa-her"] and [r["seed"] for r in pooled["uvfa-her"]] == [0, 1, 2]
    table = results_table(pooled)
    row = table.splitlines()[2]
    assert "| 3 (0-2) | 3,000 | 3/3 | 2/3 |" in row  # every seed reached 0.5, seeds 0 and 2 reached 0.9
    assert "| 2,000 [" in row  # median first step at 0.5: 2,000, 2,000, 3,000
    assert "0.80 [" in row  # fresh resets 0.9, 0.4, 0.8
    setup = setup_table(pooled).splitlines()[2]
    assert "| fetch-push | uvfa | her | 3,000 | 0.40 | 256 | 3x256 | 1 | white | 0-2 | 30 (30-30) |" in setup
    early = group_runs([tmp_path / "a", tmp_path / "b"], until=2000, pool=True)
    assert "| 2,000 | 2/3 | 1/3 |" in results_table(early)  # read to 2,000 steps only
    assert "- |" in results_table(early).splitlines()[2]  # no fresh reset tests the runs at 2,000


def test_report_interval_command(tmp_path, capsys):
    write_run(tmp_path / "s" / "uvfa-her" / "seed0", 0, [0.0, 1.0])
    write_run(tmp_path / "s" / "uvfa-her" / "seed1", 1, [0.0, 0.0])
    assert main(["report", str(tmp_path / "s"), "--interval"]) == 0
    out = capsys.readouterr().out
    assert "bootstrap 95% interval" in out and "| uvfa-her | 2 (0, 1) |" in out
    assert not (tmp_path / "s" / "summary.csv").exists()  # --interval writes nothing
    assert main(["report", str(tmp_path / "s"), str(tmp_path / "s")]) == 2  # several folders: --interval only


def test_wall_table_times_the_first_evaluation_at_a_level(tmp_path, capsys):
    write_run(tmp_path / "s" / "uvfa-her" / "seed0", 0, [0.0, 1.0])  # wall_s 10 per epoch: 20 s to 0.9
    write_run(tmp_path / "s" / "uvfa-her" / "seed1", 1, [1.0, 1.0])
    assert main(["report", str(tmp_path / "s"), "--interval", "--wall", "0.9"]) == 0
    out = capsys.readouterr().out
    assert "| uvfa-her | 2 (0, 1) | 20.0 / 10.0 | 15.0 [10.0, 20.0] | 100 |" in out


def test_final_table_reads_each_runs_last_value_of_a_column(tmp_path, capsys):
    write_run(tmp_path / "s" / "uvfa-her" / "seed0", 0, [0.0, 1.0])
    write_run(tmp_path / "s" / "uvfa-her" / "seed1", 1, [0.0, 0.5])
    assert main(["report", str(tmp_path / "s"), "--interval", "--final", "test_success"]) == 0
    assert "| uvfa-her | 2 (0, 1) | 0.75 [0.50, 1.00] |" in capsys.readouterr().out


def test_fisher_lines_test_two_settings_counts(tmp_path):
    for seed in range(4):  # uvfa: no seed reaches 0.5; successor: every seed does, two reach 0.9
        write_run(tmp_path / "f" / "uvfa-her" / f"seed{seed}", seed, [0.0, 0.1, 0.0])
        write_run(tmp_path / "f" / "successor-her" / f"seed{seed}", seed, [0.0, 0.6, 0.9 if seed < 2 else 0.5])
    groups = group_runs(tmp_path / "f")
    text = fisher_lines(groups)
    assert "- 0.5: 0/4 against 4/4, p = 0.0286" in text  # 2 / C(8, 4) = 2/70
    assert "- 0.9: 0/4 against 2/4, p = 0.429" in text
    assert "runs read to 3,000 env steps" in text
    assert "- 0.5: 0/4 against 0/4, p = 1" in fisher_lines(group_runs(tmp_path / "f", until=1000))
    with pytest.raises(ValueError, match="two settings"):
        fisher_lines({"uvfa-her": groups["uvfa-her"]})
    assert main(["report", str(tmp_path / "f"), "--interval", "--fisher"]) == 0
