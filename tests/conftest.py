"""Suite-wide test settings."""

from __future__ import annotations

from pathlib import Path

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
# Compiling the batch-of-one packages takes ~2 min. It runs in a background process from the end
# of collection while the other tests run; tests/envs/test_aot.py is moved to the end and waits
# for it. Under pytest-xdist every worker collects, so the build directory is shared by the
# whole test run (named once, in pytest_configure) and only the first worker to claim it
# starts the build: one compile per run, not one per worker. The controller (or the only
# process) removes it at the end.
_AOT_SCRIPT = (
    "import sys, traceback\n"
    "from pathlib import Path\n"
    "root = Path(sys.argv[1])\n"
    "try:\n"
    "    import torch; torch.set_num_threads(1)\n"
    "    from cz150_marl.envs import aot\n"
    "    from cz150_marl.envs.core import GameCore\n"
    "    core = GameCore()\n"
    "    for kind in aot.KINDS:\n"
    "        aot.build_package(core, 1, kind=kind)\n"
    "    rc = 0\n"
    "except BaseException:\n"
    "    traceback.print_exc()\n"
    "    rc = 1\n"
    "(root / 'rc.tmp').write_text(str(rc))\n"
    "(root / 'rc.tmp').replace(root / 'rc')\n"
)


def pytest_configure(config):
    """Name this test run once, in the controller: xdist's workers inherit the environment."""
    import os
    import uuid

    os.environ.setdefault("CZ150_TEST_RUN", uuid.uuid4().hex)


def _aot_root() -> Path:
    import os
    import tempfile

    return Path(tempfile.gettempdir()) / f"cz150_aot_test_{os.environ['CZ150_TEST_RUN']}"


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

    root = _aot_root()
    root.mkdir(parents=True, exist_ok=True)
    try:  # the first process to claim the directory builds; the others wait for its result
        os.close(os.open(root / "claimed", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return
    env = dict(os.environ, CZ150_CACHE_DIR=str(root), CZ150_AOT="1")
    with open(root / "build.log", "w") as log:
        proc = subprocess.Popen([sys.executable, "-c", _AOT_SCRIPT, str(root)], env=env,
                                stdout=log, stderr=subprocess.STDOUT)
    (root / "pid").write_text(str(proc.pid))


def pytest_sessionfinish(session, exitstatus):
    if hasattr(session.config, "workerinput"):
        return  # an xdist worker: the controller cleans up once every worker is done
    import os
    import shutil
    import signal

    root = _aot_root()
    if not root.is_dir():
        return
    pid = root / "pid"
    if pid.is_file() and not (root / "rc").is_file():
        try:
            os.kill(int(pid.read_text()), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="session")
def aot_cache_dir():
    """The cache directory holding the default config's batch-of-one packages (waits for the
    background build started at collection; builds here if none was started)."""
    import time

    root = _aot_root()
    if not (root / "claimed").is_file():
        import tempfile

        from cz150_marl.envs import aot
        from cz150_marl.envs.core import GameCore

        root = Path(tempfile.mkdtemp(prefix="cz150_aot_test_"))
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("CZ150_CACHE_DIR", str(root))
            for kind in aot.KINDS:
                aot.build_package(GameCore(), 1, kind=kind)
        return root
    deadline = time.monotonic() + 1800
    while not (root / "rc").is_file():
        assert time.monotonic() < deadline, "the AOT package build did not finish in 30 min"
        time.sleep(1.0)
    log = root / "build.log"
    assert (root / "rc").read_text() == "0", log.read_text()[-3000:] if log.is_file() else ""
    return root


# ------------------------------------------------------------------ the shared RARL smoke run
@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One RARL smoke run (``experiment=smoke``: aircraft and adversary policies, checkpoints,
    TensorBoard) for every test that only reads its outputs. Trained once per test run: under
    pytest-xdist the workers share the run's base temporary directory, and the first to take
    the lock trains while the others wait for it."""
    import os
    import subprocess
    import sys

    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # .../pytest-N/popen-gwK -> .../pytest-N, this run's
    run_dir = base / "smoke_rarl"
    with FileLock(str(base / "smoke_rarl.lock")):
        if not (base / "smoke_rarl.done").is_file():
            repo = Path(__file__).resolve().parents[1]
            cmd = [sys.executable, str(repo / "train.py"), "experiment=smoke",
                   f"hydra.run.dir={run_dir}", "logging.progress=false"]
            env = dict(os.environ, PYTHONHASHSEED="0", OMP_NUM_THREADS="1")
            proc = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=300,
                                  env=env)
            assert proc.returncode == 0, (f"train.py failed ({proc.returncode}):\n"
                                          f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
            (base / "smoke_rarl.done").touch()
    return run_dir


# ----------------------------------------------------------------- Hydra composition of conf/
@pytest.fixture(scope="session")
def compose_conf():
    """``compose_conf(config_name, *overrides)``: the plain, resolved container that Hydra
    composes from ``conf/`` (as ``train.py`` / ``evaluate.py`` would, without the ``hydra``
    node), after :func:`cz150_marl.config_store.register_configs`."""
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
