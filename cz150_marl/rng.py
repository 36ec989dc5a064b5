"""Counter-based random numbers: per-env reproducible streams for batched simulation.

Every random draw of the simulator is a pure function of (env seed, episode, step, channel),
computed by an integer hash (Wellons' "lowbias32" finaliser, applied in cascade). So

* sub-environment i of a batch draws exactly what a single environment with the same seed draws,
  whatever the batch size or device (a PettingZoo env and the batched TorchRL env agree);
* nothing stateful needs saving to reproduce or resume a simulation;
* the draws fuse into the step kernel under ``torch.compile`` and run on GPU.

All integers are kept below 2^32 inside int64 tensors; multiplications are split so that no
intermediate exceeds 2^63 (no reliance on overflow).
"""

from __future__ import annotations

import math

import torch

_MASK = 0xFFFFFFFF

# Channel blocks (per step) so that streams never overlap.
CH_DRYDEN = 0  # 5 normals
CH_SENSOR = 16  # 13 normals
CH_GPS = 42  # 3 normals (GPS ground velocity)
CH_STOCHASTIC = 48  # 6 uniforms
CH_DWELL = 54  # dwell process: phases +0..5, pick +6 (step -1); signs +0..5 (step = block);
#                roll-yaw coupling coin +7 (step = dCL's block)
CH_RESET = 64  # reset draws: wind +0..1, pattern/delay +2..3, offsets +8..31, Delta_C_0 +32..37,
#                Dryden +40..49
N_RESET = 50  # channels of the reset block
CH_AIRDATA = CH_RESET + N_RESET  # 2 normals (air-data probe: alpha, beta)


def _mul32(h: torch.Tensor, c: int) -> torch.Tensor:
    """(h * c) mod 2^32 for h < 2^32 without int64 overflow."""
    hi, lo = c >> 16, c & 0xFFFF
    return (((h * hi) & 0xFFFF) << 16) + h * lo & _MASK


def mix32(h: torch.Tensor) -> torch.Tensor:
    """lowbias32 integer hash of 32-bit values held in an int64 tensor."""
    h = h & _MASK
    h = h ^ (h >> 16)
    h = _mul32(h, 0x7FEB352D)
    h = h ^ (h >> 15)
    h = _mul32(h, 0x846CA68B)
    return h ^ (h >> 16)


def episode_key(seed: torch.Tensor, episode: torch.Tensor) -> torch.Tensor:
    """Per-(seed, episode) 32-bit key (B,) int64."""
    h = mix32(seed & _MASK ^ mix32((seed >> 32) + 0x3C6EF372))
    return mix32(h + _mul32(episode & _MASK, 0x9E3779B9))


def uniform(key: torch.Tensor, step: torch.Tensor, channel: int, n: int,
            dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Uniform draws in (0, 1), shape (B, n), for channels channel .. channel + n - 1.

    Args:
        key: (B,) int64 episode keys (:func:`episode_key`).
        step: (B,) int64 step counters (or a scalar tensor).
        channel: first channel index. n: number of channels.
        dtype: output float dtype.
    """
    base = mix32(key ^ mix32(step + 0x632BE5AB))
    ch = torch.arange(channel, channel + n, device=key.device, dtype=torch.int64)
    h = mix32(base.unsqueeze(-1) + _mul32(ch, 0x2545F491))
    # 24 high-quality bits -> (0, 1) exactly representable in float32
    return ((h >> 8).to(dtype) + 0.5) * (1.0 / 16777216.0)


def normal(key: torch.Tensor, step: torch.Tensor, channel: int, n: int,
           dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Standard normal draws (B, n) by Box-Muller from 2n uniforms of channels channel.."""
    return box_muller(uniform(key, step, channel, 2 * n, dtype))


def box_muller(u: torch.Tensor) -> torch.Tensor:
    """Standard normals (..., n) from uniforms (..., 2n): the first half radii, the second angles.

    ``normal(key, step, c, n)`` is ``box_muller(u[..., c - c0 : c - c0 + 2n])`` of a wider
    ``u = uniform(key, step, c0, m)`` block (channels are hashed independently), which is how
    a reset draws all its numbers in one pass.
    """
    n = u.shape[-1] // 2
    u1, u2 = u[..., :n], u[..., n:2 * n]
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos((2.0 * math.pi) * u2)
