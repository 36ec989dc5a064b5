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
from torch.func import jacfwd, vmap

from cz150_marl.aircraft import AircraftParams
from cz150_marl.paths import GAMMA_REF, K_REF
from cz150_marl.physics import command_limits, state_derivative
from cz150_marl.physics import state as S
from cz150_marl.trim import trim

CHANNELS = ("dE", "dA", "dR", "dT")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airspeed", type=float, default=21.0)
    args = ap.parse_args()
    torch.set_default_dtype(torch.float64)
    torch.set_num_threads(1)
    params, speed = AircraftParams(), args.airspeed
    lo, hi = (t.to(torch.float64) for t in command_limits(params))
    u = params.uncertainty
    vertices = torch.tensor(list(itertools.product(*zip(u.delta_min, u.delta_max, strict=True))))
    betas = torch.linspace(-0.35, 0.35, 15)
    segments = [(1e-9, 0.0)] + [(k, g) for k in K_REF for g in GAMMA_REF]

    def residual(z, beta, kappa, gamma, dc):
        a, phi, th = z[0], z[1], z[2]
        turn = kappa * speed * torch.cos(gamma)
        zero = torch.zeros_like(a)
        x = torch.stack([zero, zero, zero, speed * torch.cos(a) * torch.cos(beta),
                         speed * torch.sin(beta), speed * torch.sin(a) * torch.cos(beta),
                         phi, th, zero, -torch.sin(th) * turn,
                         torch.sin(phi) * torch.cos(th) * turn,
                         torch.cos(phi) * torch.cos(th) * turn, z[3], z[4], z[5], z[6]])
        xd = state_derivative(x, x[S.ACT], params, delta_c=dc)
        return torch.cat([xd[S.VEL], xd[S.RATES], (xd[2] + speed * torch.sin(gamma)).reshape(1)])

    res, jac = vmap(residual), vmap(jacfwd(residual))
    grid = list(itertools.product(range(len(segments)), range(len(vertices)), range(len(betas))))
    seg = torch.tensor([g[0] for g in grid])
    kappa = torch.tensor([segments[i][0] for i in seg.tolist()])
    gamma = torch.tensor([segments[i][1] for i in seg.tolist()])
    beta = betas[torch.tensor([g[2] for g in grid])]
    dc = vertices[torch.tensor([g[1] for g in grid])]
    starts = []
    for k, g in segments:
        t = trim(k, g, airspeed=speed, params=params)
        starts.append(torch.tensor([t.alpha, t.phi, t.theta, *t.delta_cmd]))
    z = torch.stack(starts)[seg].clone()
    limit = torch.tensor([0.1] * 6 + [10.0])
    for _ in range(60):
        step = torch.linalg.lstsq(jac(z, beta, kappa, gamma, dc),
                                  -res(z, beta, kappa, gamma, dc).unsqueeze(-1)).solution
        z = z + torch.maximum(torch.minimum(step.squeeze(-1), limit), -limit)
    converged = res(z, beta, kappa, gamma, dc).norm(dim=-1) < 1e-7
    cmd = z[:, 3:]
    margin = (torch.minimum(cmd - lo, hi - cmd) / (hi - lo))  # (N, 4), < 0 outside
    ok = converged & (margin.min(-1).values >= 0) & (z[:, 0].abs() <= 0.35)
    shape = (len(segments), len(vertices), len(betas))
    ok, converged = ok.view(shape), converged.view(shape)
    margin = margin.view(*shape, 4)
    print(f"airspeed {speed} m/s; {len(vertices)} vertices of the Delta_C box; "
          f"beta in [{betas[0]:.2f}, {betas[-1]:.2f}] rad")
    for i, (k, g) in enumerate(segments):
        m = torch.where(converged[i], margin[i].min(-1).values, torch.tensor(-9.0))
        best = m.argmax(-1)  # best beta per vertex
        worst = int(m.max(-1).values.argmin())
        per = margin[i, worst, best[worst]]
        name = "straight" if abs(k) < 1e-6 else f"turn kappa {k:+.3f} gamma {g:+.2f}"
        print(f"{name:32s} holdable {int(ok[i].any(-1).sum()):2d}/64   worst vertex: margin "
              f"{float(per.min()):+.3f} ({CHANNELS[int(per.argmin())]} binds)")


if __name__ == "__main__":
    main()
