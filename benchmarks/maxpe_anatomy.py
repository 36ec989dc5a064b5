"""What a controller's MaxPE is made of: where in the flight, in which axis, at what bank.

Runs ``evaluate.py`` (the same Hydra overrides, the same trials) with a per-step recorder on
every controller and condition, and prints per controller and condition:

* the MaxPE and the path-frame components of the error at each trial's maximum (cross-track,
  down; along-track is ~0 by the projection), and the share of trials whose maximum is
  mostly cross-track;
* the MaxPE by turn radius (the tight patterns |kappa| = 0.02 against the wide ones) and by
  the segment the maximum falls in (S1, T1, S2, T2, docs/modelling.md, "Reference paths");
* the MaxPE by the largest bank angle the trial flew, and how often the aileron command sat
  at a limit and the integrating trim's aileron bias at its bound (``env.auto_trim``);
* every failed trial: the limit it broke, its pattern, the held Delta_C_L, the airspeed at the
  end and the largest it flew, and how often the rudder command sat at a limit (docs/learning.md,
  section 5, "A lead on the attitude limiters").

A diagnostic, not a test: it prints figures and asserts nothing (docs/learning.md, section 5,
"What the adversarial MaxPE is made of"). The evaluation's own outputs go to ``--out``; the
evaluation adversary is the shipped one (``results/runs/adversary_vs_uic``) unless an
``adversary.run=`` override names another.

Usage:
    python benchmarks/maxpe_anatomy.py --out OUT [--json] -- \
        "runs=[results/runs/trimbank_he47_s0]" 'baselines=[]' checkpoint=iter_0200 \
        'conditions=[adversarial]' n_trials=500 \
        protection=env env.alpha_limiter=true env.speed_protection=true env.bank_limiter=true \
        integrator=env env.path_integrator=true
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from cz150_marl.envs.core import END_CAUSES
from cz150_marl.physics.dynamics import relative_velocity

REPO = Path(__file__).resolve().parents[1]
SEGMENTS = ("S1", "T1", "S2", "T2")
PHI_BINS = (0.0, 55.0, 60.0, 65.0, 70.0, 180.0)


class Recorder:
    """Per-trial running statistics of one controller under one condition (``on_step``)."""

    def __init__(self, core, n_trials: int) -> None:
        from cz150_marl.physics import state as S

        self.core, self.S = core, S
        bank = core.bank
        starts = [[seg.s_start for seg in p.segments] + [p.segments[-1].s_end]
                  for p in bank.paths]
        self.starts = torch.tensor(starts, dtype=torch.float64)
        self.kappa = np.array([k for k, _ in bank.patterns])
        n = n_trials
        self.max_err = np.zeros(n)
        self.at_max = np.zeros((n, 3))
        self.seg_at_max = np.zeros(n, dtype=int)
        self.max_phi = np.zeros(n)
        self.pattern = np.zeros(n, dtype=int)
        self.steps = np.zeros(n)
        self.sat_da = np.zeros(n)
        self.bias_at_limit = np.zeros(n)
        self.trim = bool(getattr(core, "auto_trim", False))
        self.sat_dr = np.zeros(n)
        self.v_max = np.zeros(n)
        self.v_end = np.zeros(n)
        self.dc_l = np.zeros(n)
        self.end = np.zeros(n, dtype=int)  # 0: flew the whole episode, else 1 + END_CAUSES index

    def __call__(self, new, out, slot_trial, live) -> None:
        if not bool(live.any()):
            return
        S = self.S
        idx = live.nonzero().squeeze(-1)
        trial = slot_trial[idx].cpu().numpy()
        pattern, s = new["pattern"][idx], new["s"][idx]
        ref = self.core.bank.lookup(pattern, s)
        e = self.core.bank.path_frame_error(new["x"][idx][:, S.POS], ref)
        e = e.to(torch.float64).cpu().numpy()
        norm = out["path_error"][idx].to(torch.float64).cpu().numpy()
        st = self.starts[pattern.cpu()]
        lap = torch.remainder(s.cpu().to(torch.float64), st[:, -1])
        seg = (lap.unsqueeze(-1) >= st[:, 1:4]).sum(-1).numpy()
        phi = np.degrees(new["x"][idx][:, S.EULER][:, 0].abs().to(torch.float64).cpu().numpy())
        better = norm > self.max_err[trial]
        self.max_err[trial[better]] = norm[better]
        self.at_max[trial[better]] = e[better]
        self.seg_at_max[trial[better]] = seg[better]
        self.max_phi[trial] = np.maximum(self.max_phi[trial], phi)
        self.pattern[trial] = pattern.cpu().numpy()
        self.steps[trial] += 1
        self.sat_da[trial] += out["saturated"][idx][:, 1].cpu().numpy()
        self.sat_dr[trial] += out["saturated"][idx][:, 2].cpu().numpy()
        v = relative_velocity(new["x"], new["wind"], self.core.gust(new)).norm(dim=-1)[idx]
        v = v.to(torch.float64).cpu().numpy()
        self.v_max[trial] = np.maximum(self.v_max[trial], v)
        ended = out["end_cause"][idx].cpu().numpy().astype(int)
        stop = ended > 0
        self.end[trial[stop]] = ended[stop]
        self.v_end[trial[stop]] = v[stop]
        self.dc_l[trial[stop]] = new["delta_c"][idx][stop][:, 3].to(torch.float64).cpu().numpy()
        if self.trim and "trim_bias" in new:
            bound = float(self.core._trim_limit[1])
            b = new["trim_bias"][idx][:, 1].abs().cpu().numpy()
            self.bias_at_limit[trial] += b >= 0.98 * bound

    def summary(self) -> dict:
        m = self.max_err
        tight = np.abs(self.kappa[self.pattern]) > 0.015
        lateral = np.abs(self.at_max[:, 1]) >= np.abs(self.at_max[:, 2])
        out = {
            "trials": int(m.size), "maxpe": float(m.mean()),
            "at_max_abs_cross": float(np.abs(self.at_max[:, 1]).mean()),
            "at_max_abs_down": float(np.abs(self.at_max[:, 2]).mean()),
            "share_lateral": float(lateral.mean()),
            "maxpe_tight": float(m[tight].mean()) if tight.any() else float("nan"),
            "maxpe_wide": float(m[~tight].mean()) if (~tight).any() else float("nan"),
            "by_segment": {name: {"trials": int((self.seg_at_max == i).sum()),
                                  "maxpe": float(m[self.seg_at_max == i].mean())
                                  if (self.seg_at_max == i).any() else float("nan")}
                           for i, name in enumerate(SEGMENTS)},
            "by_max_bank_deg": {},
            "aileron_saturated_share": float(self.sat_da.sum() / self.steps.sum()),
            "aileron_saturated_share_tight": float(self.sat_da[tight].sum()
                                                   / max(self.steps[tight].sum(), 1)),
        }
        for lo, hi in zip(PHI_BINS, PHI_BINS[1:], strict=False):
            sel = (self.max_phi >= lo) & (self.max_phi < hi)
            out["by_max_bank_deg"][f"{lo:g}-{hi:g}"] = {
                "trials": int(sel.sum()),
                "maxpe": float(m[sel].mean()) if sel.any() else float("nan")}
        if self.trim:
            out["trim_bias_at_bound_share"] = float(self.bias_at_limit.sum() / self.steps.sum())
        patterns = self.core.bank.patterns
        out["failures"] = [
            {"trial": int(i), "end": END_CAUSES[self.end[i] - 1],
             "kappa": float(patterns[self.pattern[i]][0]),
             "gamma": float(patterns[self.pattern[i]][1]), "dc_L": float(self.dc_l[i]),
             "airspeed_end": float(self.v_end[i]), "airspeed_max": float(self.v_max[i]),
             "rudder_saturated_share": float(self.sat_dr[i] / self.steps[i])}
            for i in np.flatnonzero(self.end > 0)]
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/maxpe_anatomy"))
    ap.add_argument("--json", action="store_true", help="print one JSON line at the end")
    ap.add_argument("overrides", nargs="*", help="evaluate.py overrides (after --)")
    args = ap.parse_args()

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from cz150_marl.config_store import register_configs
    from cz150_marl.evaluation.config import eval_config_from_dict
    from cz150_marl.evaluation.pipeline import evaluate

    register_configs()
    overrides = list(args.overrides)
    if not any(o.startswith("adversary.run=") for o in overrides):
        overrides.append(f"adversary.run={REPO / 'results/runs/adversary_vs_uic'}")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("evaluate", overrides=["figures=false", "example.enabled=false",
                                             *overrides])
    eval_cfg = eval_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    recorders: dict[str, Recorder] = {}

    def hook(controller: str, condition: str, core) -> Recorder:
        rec = Recorder(core, eval_cfg.n_trials)
        recorders[f"{controller} / {condition}"] = rec
        return rec

    args.out.mkdir(parents=True, exist_ok=True)
    evaluate(eval_cfg, args.out, step_hook=hook)
    result = {k: r.summary() for k, r in recorders.items()}
    for name, r in result.items():
        print(f"\n{name}: {r['trials']} trials, MaxPE {r['maxpe']:.2f} m")
        print(f"  at each trial's maximum: |cross| {r['at_max_abs_cross']:.2f} m, |down| "
              f"{r['at_max_abs_down']:.2f} m; mostly cross-track in "
              f"{100 * r['share_lateral']:.0f} % of the trials")
        print(f"  MaxPE tight turns (|kappa| 0.02) {r['maxpe_tight']:.2f} m, wide "
              f"{r['maxpe_wide']:.2f} m")
        print("  by the segment of the maximum: " + ", ".join(
            f"{k} {v['trials']} trials {v['maxpe']:.2f} m" for k, v in r["by_segment"].items()))
        print("  by the largest |bank| flown [deg]: " + ", ".join(
            f"{k}: {v['trials']} trials {v['maxpe']:.2f} m"
            for k, v in r["by_max_bank_deg"].items()))
        line = (f"  aileron command at a limit {100 * r['aileron_saturated_share']:.1f} % of the "
                f"steps ({100 * r['aileron_saturated_share_tight']:.1f} % in the tight patterns)")
        if "trim_bias_at_bound_share" in r:
            line += (f"; the trim's aileron bias at its bound "
                     f"{100 * r['trim_bias_at_bound_share']:.1f} %")
        print(line)
        print(f"  {len(r['failures'])} failed trials" + (":" if r["failures"] else ""))
        for f in r["failures"]:
            print(f"    trial {f['trial']:4d} {f['end']:10s} kappa {f['kappa']:+.3f} gamma "
                  f"{f['gamma']:+.2f} dC_L {f['dc_L']:+.4f}  airspeed {f['airspeed_end']:.1f} "
                  f"m/s at the end ({f['airspeed_max']:.1f} max), rudder at a limit "
                  f"{100 * f['rudder_saturated_share']:.0f} % of the steps")
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
