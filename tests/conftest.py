"""Suite-wide test settings."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    """One torch thread: the suite's small eager tensors are latency bound, and a second thread
    only spins against the other tests' processes on a 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(autouse=True)
def _no_background_compiles(monkeypatch):
    """Eager single / vector envs in the suite (``CZ150_AOT=0``): no test starts a background
    compile or depends on what the user's cache holds. tests/envs/test_aot.py turns it on."""
    monkeypatch.setenv("CZ150_AOT", "0")


# ---------------------------------------------------------------- AOT packages for test_aot.py
# Compiling the batch-of-one packages takes ~2 min. The suite runs in one process, so the
# compile runs in a background process from the end of collection, on the second core, while
# the other tests run; tests/envs/test_aot.py is moved to the end and waits for it.
_AOT_BUILD: dict = {}
_AOT_SCRIPT = (
    "import torch; torch.set_num_threads(1)\n"
    "from cz150_marl.envs import aot\n"
    "from cz150_marl.envs.core import GameCore\n"
    "core = GameCore()\n"
    "for kind in aot.KINDS:\n"
    "    aot.build_package(core, 1, kind=kind)\n"
)


#: Fixtures that train a smoke run in a subprocess or linearise the 25 UIC plants: every test
#: that uses one is marked slow (pytest -m 'not slow' then runs in about a minute).
_SLOW_FIXTURES = frozenset({"run_dir", "exported", "smoke_run", "plants"})


def pytest_itemcollected(item):
    if _SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
        item.add_marker(pytest.mark.slow)


@pytest.hookimpl(trylast=True)  # after -m / -k deselection: build only when test_aot.py runs
def pytest_collection_modifyitems(config, items):
    aot_items = [it for it in items if "test_aot.py" in it.nodeid]
    if not aot_items:
        return
    items[:] = [it for it in items if it not in aot_items] + aot_items
    import os
    import subprocess
    import sys
    import tempfile

    root = tempfile.mkdtemp(prefix="cz150_aot_test_")
    env = dict(os.environ, CZ150_CACHE_DIR=root, CZ150_AOT="1")
    log = open(os.path.join(root, "build.log"), "w")  # noqa: SIM115 (closed at session end)
    _AOT_BUILD.update(root=root, log=log, proc=subprocess.Popen(
        [sys.executable, "-c", _AOT_SCRIPT], env=env, stdout=log, stderr=subprocess.STDOUT))


def pytest_sessionfinish(session, exitstatus):
    proc = _AOT_BUILD.get("proc")
    if proc is not None and proc.poll() is None:
        proc.kill()
    if _AOT_BUILD.get("log") is not None:
        import shutil

        _AOT_BUILD["log"].close()
        shutil.rmtree(_AOT_BUILD["root"], ignore_errors=True)


@pytest.fixture(scope="session")
def aot_cache_dir():
    """The cache directory holding the default config's batch-of-one packages (waits for the
    background build started at collection; builds here if it was not started)."""
    from pathlib import Path

    if "proc" not in _AOT_BUILD:
        import tempfile

        from cz150_marl.envs import aot
        from cz150_marl.envs.core import GameCore

        root = Path(tempfile.mkdtemp(prefix="cz150_aot_test_"))
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("CZ150_CACHE_DIR", str(root))
            for kind in aot.KINDS:
                aot.build_package(GameCore(), 1, kind=kind)
        return root
    rc = _AOT_BUILD["proc"].wait(timeout=1800)
    root = Path(_AOT_BUILD["root"])
    assert rc == 0, (root / "build.log").read_text()[-3000:]
    return root


# ----------------------------------------------------------------- Hydra composition of conf/
@pytest.fixture(scope="session")
def compose_conf():
    """``compose_conf(config_name, *overrides)``: the plain, resolved container that Hydra
    composes from ``conf/`` (as ``train.py`` / ``evaluate.py`` would, without the ``hydra``
    node), after :func:`cz150_marl.config_store.register_configs`."""
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from cz150_marl.config_store import register_configs

    conf = Path(__file__).resolve().parents[1] / "conf"

    def _compose(config_name: str, *overrides: str) -> dict:
        register_configs()
        with initialize_config_dir(str(conf), version_base="1.3"):
            cfg = compose(config_name, overrides=list(overrides))
        return OmegaConf.to_container(cfg, resolve=True)

    return _compose
