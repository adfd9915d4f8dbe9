"""Helpers shared by the test modules."""
import pytest

import esm_lite.train as train_module


@pytest.fixture
def interrupted_run(monkeypatch):
    """interrupted_run(config, out, epoch=3): train into ``out`` and raise KeyboardInterrupt at
    that epoch's evaluation, as if the machine went down mid-epoch."""

    def run(config, out, epoch=3):
        real_evaluate, calls = train_module.evaluate, []

        def crash(*args, **kwargs):
            calls.append(1)
            if len(calls) == epoch:
                raise KeyboardInterrupt
            return real_evaluate(*args, **kwargs)

        monkeypatch.setattr(train_module, "evaluate", crash)
        with pytest.raises(KeyboardInterrupt):
            train_module.train(config, out, progress_bar=False)
        monkeypatch.setattr(train_module, "evaluate", real_evaluate)

    return run


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """The student editions' executions are ``slow``: they run the sources' cells with the exercises
    as stubs, so the fast run executes each notebook once (the sources) and CI runs both."""
    for item in items:
        if "notebooks/student/" in item.path.as_posix():
            item.add_marker(pytest.mark.slow)
