"""Long correctness checks, excluded by default (``python -m pytest -m slow`` runs them): the
same properties the fast tests check on tiny runs, on runs of the size the experiments use."""
import pytest

from esm_lite.config import TrainConfig
from esm_lite.runs import read_progress
from esm_lite.train import train

pytestmark = pytest.mark.slow


def rows(run):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in read_progress(run.progress_path)]


def test_esm_run_resumed_equals_uninterrupted_with_its_default_settings(tmp_path, interrupted_run):
    """ESM on point-smaze with the maze defaults (selector state, coverage, psi columns), 4,000 steps."""
    config = TrainConfig.for_task("point-smaze", critic="successor", goals="esm", steps=4000, seed=3)
    full = train(config, tmp_path / "full", progress_bar=False)
    interrupted_run(config, tmp_path / "cut", epoch=3)
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    assert rows(resumed) == rows(full)
    assert (resumed.dir / "rollouts.csv").read_text() == (full.dir / "rollouts.csv").read_text()


@pytest.mark.parametrize("critic", ["successor", "uvfa"])  # fetch-push's default, and the UVFA critic
def test_fetch_push_in_subprocesses_equals_in_process(tmp_path, critic):
    """fetch-push for 2,000 steps: --num-envs 2 gives the rows of --num-envs 1."""
    here = train(TrainConfig.for_task("fetch-push", critic=critic, steps=2000), tmp_path / "here", progress_bar=False)
    apart = train(TrainConfig.for_task("fetch-push", critic=critic, steps=2000, num_envs=2), tmp_path / "apart",
                  progress_bar=False)
    assert rows(apart) == rows(here)
