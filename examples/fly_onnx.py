"""Fly one episode of the simulator with an exported ONNX policy (ONNX Runtime only).

The exported model (``python -m cz150_marl.export <run_dir>``) is evaluated by ONNX Runtime
alone; the simulator (:class:`cz150_marl.envs.core.GameCore`, the run's config) closes the loop:
each step it builds the physical observation the flight computer would build, ONNX Runtime
returns ``delta_cmd_offset`` (= delta_cmd - delta_cmd_ref, rad / rev/s), and the simulator
applies it. MPE and MaxPE of the trial (docs/evaluation.md) are printed; with
``--compare-torch`` the trained PyTorch policy flies the same trial (same trial seed: pattern,
wind, turbulence, sensor noise, delay) and both rows are printed with their difference.

Examples:
    python examples/fly_onnx.py outputs/run/export/policy.onnx
    python examples/fly_onnx.py policy.onnx --seed 3 --uncertainty none --compare-torch
    python examples/fly_onnx.py policy.onnx --run-dir outputs/run --max-steps 500

The run directory (for the simulator's config, and the PyTorch policy when comparing) is
read from the sidecar ``policy.json`` unless ``--run-dir`` is given; the simulator flies the
flight computer the sidecar describes (the run's own settings, or the export's
``--flight-computer`` overrides).

"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cz150_marl.evaluation.trials import fly_episodes, torch_controller
from cz150_marl.export import (
    load_run,
    load_run_config,
    make_core,
    onnx_controller,
    require_deploy,
    with_flight_computer,
)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("onnx", help="exported model (policy.onnx)")
    ap.add_argument("--sidecar", default=None, help="JSON sidecar (default: <onnx>.json)")
    ap.add_argument("--run-dir", default=None, help="run directory (default: from the sidecar)")
    ap.add_argument("--seed", type=int, default=0, help="trial seed")
    ap.add_argument("--pattern", type=int, default=None, help="pattern index (default: drawn)")
    ap.add_argument("--uncertainty", choices=("stochastic", "none", "adversarial"),
                    default="stochastic", help="Delta_C during the trial (adversarial: the "
                                               "run's own adversary)")
    ap.add_argument("--max-steps", type=int, default=None, help="cap the episode length")
    ap.add_argument("--compare-torch", action="store_true",
                    help="also fly the PyTorch policy on the same trial")
    args = ap.parse_args(argv)

    require_deploy()  # clear message naming the 'deploy' extra if onnxruntime is missing
    onnx_path = Path(args.onnx)
    sidecar_path = Path(args.sidecar) if args.sidecar else onnx_path.with_suffix(".json")
    sidecar = json.loads(sidecar_path.read_text())
    run_dir = Path(args.run_dir or sidecar["source"]["run_dir"])
    # the flight computer the sidecar describes: the run's own, or the export's overrides
    overrides = (sidecar.get("flight_computer") or {}).get("overrides") or {}
    cfg = with_flight_computer(load_run_config(run_dir), overrides)
    core = make_core(cfg, args.uncertainty)

    controllers = {"onnx": onnx_controller(onnx_path, sidecar["action_half_range"])}
    adversary = None
    if args.compare_torch or args.uncertainty == "adversarial":
        run = load_run(run_dir, sidecar["source"]["checkpoint"])
        adversary = run.adversary
        if args.compare_torch:
            controllers["torch"] = torch_controller(run.aircraft)
    res = fly_episodes(core, controllers, seed=args.seed, pattern=args.pattern,
                       max_steps=args.max_steps, adversary=adversary)

    first = next(iter(res.values()))
    pat = core.bank.patterns[first["pattern"]]
    print(f"trial seed {args.seed}, pattern (kappa, gamma) = {pat}, uncertainty "
          f"{args.uncertainty}, dt {cfg.env.dt} s")
    print(f"{'controller':>10s} {'steps':>6s} {'MPE [m]':>10s} {'MaxPE [m]':>10s} failed")
    for name, r in res.items():
        print(f"{name:>10s} {r['steps']:6d} {r['mpe']:10.4f} {r['maxpe']:10.4f} {r['failed']}")
    if "torch" in res:
        d_mpe = abs(res["onnx"]["mpe"] - res["torch"]["mpe"])
        d_max = abs(res["onnx"]["maxpe"] - res["torch"]["maxpe"])
        print(f"|onnx - torch|: MPE {d_mpe:.2e} m, MaxPE {d_max:.2e} m")
    return res


if __name__ == "__main__":
    try:
        main()
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(3)
