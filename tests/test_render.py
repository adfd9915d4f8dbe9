"""Rendering needs an OpenGL backend, which the tests never do: the clear error without one,
and the strip of frames on synthetic images."""
import numpy as np
import pytest

from esm_lite import render
from esm_lite.tasks import get_task


def test_without_a_backend_the_error_names_the_fix(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    env = get_task("point-umaze").make_env()
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="MUJOCO_GL=osmesa"):
        render.frame(env, "point-umaze")
    env.close()


def test_strip_picks_evenly_spaced_frames():
    frames = [(step, np.full((24, 32, 3), step, np.uint8), step == 40) for step in range(0, 50, 5)]
    fig = render.strip(frames, "ten frames", columns=4)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["step 0", "step 15", "step 30", "step 45"]
    assert render.strip(frames[:2], columns=6).axes[1].get_title() == "step 5"
