"""The compiled core (the training default, ``train.compile_env``) equals the eager one.

Inductor's kernels of the step graph are checked against the eager core, whole episodes, by
tests/envs/test_aot.py (the same graph, ahead-of-time compiled). Here the step goes through
dynamo and AOTAutograd only (``backend="aot_eager"``): what ``torch.compile`` adds on top of
the kernels (the graph capture, its guards, the decompositions) at a tenth of inductor's cold
compile (about 60 s of one core for this graph, most of it inductor's Python-side lowering).
The dynamic-batch reset, which no other test compiles, goes through inductor."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.core import GameCore

pytestmark = pytest.mark.slow  # compiles (the reset about 40 s, cold): pytest -m 'not slow' skips


@pytest.fixture(autouse=True)
def _scalar_kernels():
    """Compile the reset without inductor's SIMD kernels (``cpp.simdlen = 1``): the same graph,
    lowering and fusion, at under half the cold compile time (the vectorised codegen was most of
    it: about 150 s -> 60 s for the step on this 2-core machine). The vectorised kernels are
    what tests/envs/test_aot.py checks against the eager core; inductor's config is part of its
    cache key, so these kernels never stand in for the training's."""
    import torch._inductor.config as inductor_config

    with inductor_config.patch({"cpp.simdlen": 1}):
        yield


def test_compiled_step_matches_eager(monkeypatch) -> None:
    """The training graph (clipped actions), captured by dynamo with static shapes as
    ``GameCore(compile=True)`` does, run through AOTAutograd (module docstring). The UIC's
    unclipped step (``clip_action=False``) is a second graph of the same code with one branch
    constant flipped, checked eagerly elsewhere."""
    cfg = EnvConfig(uncertainty="adversarial")
    compile_ = torch.compile
    monkeypatch.setattr(torch, "compile", lambda fn, **kw: compile_(fn, backend="aot_eager", **kw))
    eager, compiled = GameCore(cfg), GameCore(cfg, compile=True)
    monkeypatch.undo()
    n = 3
    seeds, episodes = torch.arange(n), torch.zeros(n, dtype=torch.long)
    s_e = eager.initial_state(seeds, episodes)
    s_c = compiled.initial_state(seeds, episodes)
    g = torch.Generator().manual_seed(0)
    for _ in range(4):
        a = (torch.rand(n, 4, generator=g) * 2 - 1) * 1.5  # beyond [-1, 1]: the clip acts
        b = torch.rand(n, 6, generator=g) * 2 - 1
        s_e, out_e = eager.step(s_e, a, b)
        s_c, out_c = compiled.step(s_c, a, b)
        for key in ("aircraft", "adversary", "reward", "path_error", "delta_c", "cmd"):
            torch.testing.assert_close(out_c[key], out_e[key], rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(s_c["x"], s_e["x"], rtol=1e-4, atol=1e-4)
        assert torch.equal(out_c["terminated"], out_e["terminated"])


def test_compiled_fresh_matches_eager_at_any_batch() -> None:
    """The dynamic-batch compiled reset (initial state + observation) equals the eager one."""
    cfg = EnvConfig(uncertainty="adversarial")
    eager, compiled = GameCore(cfg), GameCore(cfg, compile=True)
    for n in (1, 2, 5):  # 1 is padded to 2 internally; 5 reuses the same kernel
        seeds, episodes = torch.arange(n) + 11, torch.arange(n) % 3
        s_e, o_e = eager.fresh(seeds, episodes)
        s_c, o_c = compiled.fresh(seeds, episodes)
        assert s_c.keys() == s_e.keys() and o_c.keys() == o_e.keys()
        for key, v in s_e.items():
            assert s_c[key].shape == v.shape, key
            if v.is_floating_point():
                torch.testing.assert_close(s_c[key], v, rtol=1e-5, atol=1e-4)
            else:
                assert torch.equal(s_c[key], v), key
        for key in ("aircraft", "adversary", "path_error"):
            torch.testing.assert_close(o_c[key], o_e[key], rtol=1e-4, atol=1e-5)
