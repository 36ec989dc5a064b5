"""Ahead-of-time compiled core step for small batches: the fast path of the single envs.

At a batch of one, an eager :meth:`GameCore.step` is bound by Python and per-op dispatch (a few
hundred steps/s), and ``torch.compile`` (dynamo) still spends most of each call in its guards
and its Python wrapper around the fused kernels. :class:`AotStep` instead exports
``GameCore.step_eager`` once with ``torch.export`` and compiles it with AOTInductor into a ``.pt2``
package (C++ kernels and a C++ wrapper), cached on disk; loading a cached package takes
milliseconds, and a call costs tens of microseconds (docs/benchmarks.md).

The compile takes tens of seconds, so by default it runs in a background process the first time a
configuration is seen, while the caller steps the eager core; once the package file appears, the
next call switches to it. The physics is the one :class:`~cz150_marl.envs.core.GameCore`; the
compiled step equals the eager one to float32 rounding (tests/envs/test_aot.py).

Cache: ``$CZ150_CACHE_DIR`` or ``~/.cache/cz150_marl``, one file per (configuration, aircraft,
batch, dtype, uncertainty mode, torch version, source of the package): editing the physics
invalidates it. ``CZ150_AOT=0`` turns the fast path off everywhere (eager steps only).

Two packages per (configuration, batch): ``step`` and ``fresh`` (the reset), built one after the
other. Command line (what the background process runs): ``python -m cz150_marl.envs.aot SPEC``.
"""

from __future__ import annotations

import ast
import hashlib
import logging
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from cz150_marl.envs.core import INFO_KEYS, GameCore

__all__ = ["AotStep", "aot_enabled", "cache_dir", "build_package", "package_path",
           "pack_outputs", "PACKED"]

log = logging.getLogger(__name__)
_PKG_ROOT = Path(__file__).resolve().parents[1]
#: a lock older than this (seconds) whose process is gone is taken to be stale
_STALE_LOCK_S = 1800.0
_POLL_EVERY = 64


def aot_enabled() -> bool:
    """False when ``CZ150_AOT=0`` (fast path off everywhere)."""
    return os.environ.get("CZ150_AOT", "1") != "0"


def cache_dir() -> Path:
    """Where compiled packages live (``$CZ150_CACHE_DIR`` or ``~/.cache/cz150_marl``)."""
    root = os.environ.get("CZ150_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "cz150_marl"


#: the package's sources that the compiled step is built from (the key of its cache file)
_IN_STEP = ("envs/core.py", "envs/channels.py", "envs/config.py", "physics/", "aircraft.py",
            "disturbances.py", "paths.py", "rng.py", "uncertainty.py", "trim.py")


def _code_only(source: str) -> str:
    """The module's syntax tree without docstrings: comments and docs do not change the key."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        first = body[0] if isinstance(body, list) and body else None
        if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _source_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(_PKG_ROOT.rglob("*.py")):
        rel = path.relative_to(_PKG_ROOT).as_posix()
        if not rel.startswith(_IN_STEP):
            continue
        h.update(rel.encode())
        h.update(_code_only(path.read_text()).encode())
    return h.hexdigest()


_SOURCE_DIGEST: str | None = None


KINDS = ("step", "fresh")
#: bump when what a package computes changes outside the physics (e.g. its outputs)
_FORMAT = 2
#: key of the step output that holds :func:`pack_outputs` (compiled step only)
PACKED = "packed"


def pack_outputs(out: dict[str, torch.Tensor], agents: tuple[str, ...] | list[str]
                 ) -> torch.Tensor:
    """(B, n) float32: each agent's observation then every ``INFO_KEYS`` entry, flattened.

    What the numpy adapters hand out, in one tensor: the compiled step computes it in its graph,
    so a batch-of-one step needs one transfer instead of one per key.
    """
    b = out["path_error"].shape[0]
    parts = [out[k].reshape(b, -1).to(torch.float32) for k in (*agents, *INFO_KEYS)]
    return torch.cat(parts, 1)


def package_path(core: GameCore, batch: int, kind: str = "step") -> Path:
    """The cache file of ``core``'s ``kind`` (``step`` or ``fresh``) at this batch size."""
    global _SOURCE_DIGEST
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if _SOURCE_DIGEST is None:
        _SOURCE_DIGEST = _source_digest()
    key = repr((core.cfg, core.params, int(batch), str(core.dtype), torch.__version__,
                platform.machine(), _SOURCE_DIGEST, _FORMAT))
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    return cache_dir() / "aot" / f"{kind}_b{batch}_{digest}.pt2"


class _StepModule(torch.nn.Module):
    def __init__(self, core: GameCore, adversarial: bool) -> None:
        super().__init__()
        self.core, self.adversarial = core, adversarial

    def forward(self, state: dict[str, torch.Tensor], aircraft_action: torch.Tensor,
                adversary_action: torch.Tensor) -> Any:
        new, out = self.core.step_eager(state, aircraft_action,
                                   adversary_action if self.adversarial else None)
        out = dict(out)
        out[PACKED] = pack_outputs(out, self.core.agents)
        return new, out


class _FreshModule(torch.nn.Module):
    def __init__(self, core: GameCore) -> None:
        super().__init__()
        self.core = core

    def forward(self, seed: torch.Tensor, episode: torch.Tensor) -> Any:
        return self.core.fresh_eager(seed, episode, None, None, None)


def _program(core: GameCore, batch: int, kind: str) -> Any:
    seed = torch.arange(batch, device=core.device)
    episode = torch.zeros(batch, dtype=torch.long, device=core.device)
    if kind == "fresh":
        return torch.export.export(_FreshModule(core), (seed, episode), strict=False)
    state, _ = core.fresh(seed, episode)
    a = torch.zeros(batch, core.act_dim["aircraft"], dtype=core.dtype, device=core.device)
    b = torch.zeros(batch, core.act_dim["adversary"], dtype=core.dtype, device=core.device)
    module = _StepModule(core, core.cfg.uncertainty == "adversarial")
    return torch.export.export(module, (state, a, b), strict=False)


def build_package(core: GameCore, batch: int, out: Path | None = None,
                  kind: str = "step") -> Path:
    """Export and compile ``core``'s ``kind`` at ``batch`` into ``out`` (default: the cache).

    ``kind``: ``step`` (:meth:`GameCore.step_eager`) or ``fresh`` (:meth:`GameCore.fresh` without
    overrides). Blocking (tens of seconds). The file is written under a temporary name and
    renamed, so a reader never sees half a package.
    """
    out = Path(out) if out is not None else package_path(core, batch, kind)
    out.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        program = _program(core, batch, kind)
    fd, tmp = tempfile.mkstemp(suffix=".pt2", dir=out.parent)
    os.close(fd)
    try:
        torch._inductor.aoti_compile_and_package(program, package_path=tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _take_lock(lock: Path) -> bool:
    """Create ``lock`` exclusively; clear it first if its owner is gone. True if taken."""
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(lock.read_text() or 0)
                age = time.time() - lock.stat().st_mtime
            except (OSError, ValueError):
                pid, age = 0, 0.0
            if (pid and _pid_alive(pid)) or (not pid and age < _STALE_LOCK_S):
                return False
            lock.unlink(missing_ok=True)
            continue
        os.close(fd)
        return True
    return False


def _spawn_build(core: GameCore, batch: int) -> None:
    """Start ``python -m cz150_marl.envs.aot`` (builds the step, then the reset package) in
    the background, unless one already runs for this configuration.
    """
    out = package_path(core, batch, "step")
    out.parent.mkdir(parents=True, exist_ok=True)
    lock = out.with_suffix(".lock")
    if not _take_lock(lock):
        return
    spec = out.with_suffix(".spec")
    spec.write_bytes(pickle.dumps((core.cfg, core.params, batch, str(core.device))))
    logf = open(out.with_suffix(".log"), "w")  # noqa: SIM115 (handed to the child)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "cz150_marl.envs.aot", str(spec)],
                            stdout=logf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True, env=env)
    logf.close()
    lock.write_text(str(proc.pid))
    log.info("compiling the batch-%d core step in the background (pid %d, once per "
             "configuration, about a minute); eager steps until then. Cache: %s",
             batch, proc.pid, out.parent)


class _Package:
    """One loaded package with its input / output layout read once.

    A call then skips pytree entirely (``AOTICompiledModel.__call__`` re-reads the call spec and
    walks both pytrees on every call, which at a batch of one costs more than the kernels).
    """

    def __init__(self, path: Path) -> None:
        from torch.utils import _pytree as pytree

        loader = torch._inductor.aoti_load_package(str(path)).loader
        in_spec, out_spec = (pytree.treespec_loads(s) for s in loader.get_call_spec())
        args, _ = pytree.tree_unflatten(list(range(in_spec.num_leaves)), in_spec)
        # leaves in order: dict args by key, tensor args by position
        slots: list[tuple[int, int, str | None]] = []
        for pos, arg in enumerate(args):
            if isinstance(arg, dict):
                slots += [(i, pos, k) for k, i in arg.items()]
            else:
                slots.append((arg, pos, None))
        slots.sort()
        if [i for i, _, _ in slots] != list(range(len(slots))):
            raise ValueError(f"{path}: unexpected input layout")
        self.slots = [(pos, key) for _, pos, key in slots]
        self.dict_keys = {pos: {k for p, k in self.slots if p == pos and k is not None}
                          for pos, _ in self.slots}
        outs = pytree.tree_unflatten(list(range(out_spec.num_leaves)), out_spec)
        self.outs = [list(o.items()) for o in outs]
        self.run = loader.boxed_run

    def __call__(self, *args: Any) -> tuple[dict[str, torch.Tensor], ...]:
        flat = self.run([args[p] if k is None else args[p][k] for p, k in self.slots])
        return tuple({k: flat[i] for k, i in o} for o in self.outs)


class AotStep:
    """``core.step`` and ``core.fresh`` at a fixed batch, through AOT packages when cached.

    Args:
        core: the game. batch: the batch size every call uses.
        background: no cached package yet -> compile it in a background process and use the
            eager core until it appears (default). False: compile now, blocking.
        enabled: False = always eager (also ``CZ150_AOT=0``).

    Call as ``step(state, aircraft_action, adversary_action)`` with the default
    ``clip_action`` and no adversary mask (:meth:`GameCore.step_eager`); ``adversary_action`` is
    ignored outside the adversarial mode. :meth:`fresh` is :meth:`GameCore.fresh` without
    overrides. ``compiled`` says which path the last step took.
    """

    def __init__(self, core: GameCore, batch: int, background: bool = True,
                 enabled: bool = True) -> None:
        self.core, self.batch = core, int(batch)
        self.enabled = bool(enabled) and aot_enabled() and core.device.type == "cpu"
        self._pkg: dict[str, _Package | None] = dict.fromkeys(KINDS)
        self._calls = 0
        self._checked = False
        self.compiled = False
        self.paths = ({k: package_path(core, self.batch, k) for k in KINDS} if self.enabled
                      else {})
        self.path = self.paths.get("step")
        self._zero_adv = torch.zeros(self.batch, core.act_dim["adversary"], dtype=core.dtype,
                                     device=core.device)
        if not self.enabled:
            return
        self._load()
        if not self.enabled:  # a damaged package: eager, and no rebuild over it (warned)
            return
        if not all(self._pkg.values()):
            if background:
                _spawn_build(core, self.batch)
            else:
                for kind in KINDS:
                    if self._pkg[kind] is None:
                        build_package(core, self.batch, self.paths[kind], kind)
                self._load()

    @property
    def ready(self) -> bool:
        """Both packages loaded."""
        return all(self._pkg.values())

    def _load(self) -> None:
        for kind, path in self.paths.items():
            if self._pkg[kind] is not None or not path.exists():
                continue
            try:
                self._pkg[kind] = _Package(path)
            except Exception as exc:  # a damaged or foreign file: eager from now on, say so
                log.warning("could not load %s (%s); using the eager core (delete the file "
                            "to have it rebuilt)", path, exc)
                self.enabled = False
                self._pkg = dict.fromkeys(KINDS)
                return

    def _poll(self) -> None:
        if self.enabled and not self.ready:
            self._calls += 1
            if self._calls % _POLL_EVERY == 0:
                self._load()

    def __call__(self, state: dict[str, torch.Tensor], aircraft_action: torch.Tensor,
                 adversary_action: torch.Tensor | None = None
                 ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        self._poll()
        pkg = self._pkg["step"]
        if pkg is None:
            self.compiled = False
            return self.core.step(state, aircraft_action, adversary_action)
        if not self._checked:
            if set(state) != pkg.dict_keys[0]:
                raise ValueError(f"state keys {sorted(state)} differ from the compiled step's "
                                 f"{sorted(pkg.dict_keys[0])}")
            self._checked = True
        self.compiled = True
        adv = self._zero_adv if adversary_action is None else adversary_action
        return pkg(state, aircraft_action.to(self.core.dtype), adv.to(self.core.dtype))

    def fresh(self, seed: torch.Tensor, episode: torch.Tensor
              ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """First states and observations of episodes ``episode`` (B,) of env seeds (B,)."""
        pkg = self._pkg["fresh"]
        if pkg is None:
            return self.core.fresh(seed, episode)
        return pkg(seed.to(torch.long), episode.to(torch.long))


def _main(argv: list[str]) -> None:
    spec = Path(argv[0])
    lock = spec.with_suffix(".lock")
    try:
        torch.set_num_threads(1)
        cfg, params, batch, device = pickle.loads(spec.read_bytes())
        core = GameCore(cfg, params, device=device)
        for kind in KINDS:
            t0 = time.perf_counter()
            out = build_package(core, batch, kind=kind)
            print(f"built {out} in {time.perf_counter() - t0:.1f} s", flush=True)
    finally:
        spec.unlink(missing_ok=True)
        lock.unlink(missing_ok=True)


if __name__ == "__main__":
    _main(sys.argv[1:])
