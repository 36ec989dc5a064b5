"""Can the aircraft hold each reference segment when Delta_C sits at a corner of its box?

For every segment trim of the 20 patterns (the straight legs and the 20 turns (kappa, gamma)) and
every one of the 64 vertices of the Delta_C amplitude box, look for a steady trim at the
reference airspeed with the perturbed coefficients: sideslip beta is swept over
[-0.35, 0.35] rad (a crab is allowed) and the seven trim equations of ``cz150_marl.trim`` are
solved by batched Newton for alpha, phi, theta and the four commands. A vertex is *holdable*
when some beta gives a converged trim with every command inside its limits and |alpha| <= 0.35.
Prints, per segment, the holdable vertices and the smallest relative command margin (distance
to the nearer limit over the range) of the best beta at the worst vertex, with the channel that
binds. A steady trim is necessary, not sufficient: it says which corners no controller can hold
for long, not that the others are easy.

Usage:
    python benchmarks/worst_case_trims.py [--airspeed 21]
"""

from __future__ import annotations

import argparse
import itertools

import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.paths import GAMMA_REF, K_REF
from cz150_marl.trim import holding_margin

CHANNELS = ("dE", "dA", "dR", "dT")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airspeed", type=float, default=21.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    params = AircraftParams()
    u = params.uncertainty
    vertices = torch.tensor(list(itertools.product(*zip(u.delta_min, u.delta_max, strict=True))),
                            dtype=torch.float64)
    segments = [(0.0, 0.0)] + [(k, g) for k in K_REF for g in GAMMA_REF]
    kappa = torch.tensor([k for k, _ in segments for _ in vertices], dtype=torch.float64)
    gamma = torch.tensor([g for _, g in segments for _ in vertices], dtype=torch.float64)
    hold = holding_margin(kappa, gamma, vertices.repeat(len(segments), 1), args.airspeed, params)
    margin = hold.margin.view(len(segments), len(vertices))
    print(f"airspeed {args.airspeed} m/s; {len(vertices)} vertices of the Delta_C box; "
          "beta in [-0.35, 0.35] rad")
    for i, (k, g) in enumerate(segments):
        worst = int(margin[i].argmin())
        chan = int(hold.channel.view(len(segments), -1)[i, worst])
        name = "straight" if abs(k) < 1e-6 else f"turn kappa {k:+.3f} gamma {g:+.2f}"
        print(f"{name:32s} holdable {int((margin[i] >= 0).sum()):2d}/64   worst vertex: margin "
              f"{float(margin[i, worst]):+.3f} ({CHANNELS[chan]} binds)")


if __name__ == "__main__":
    main()
