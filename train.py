"""Train RARL / stochastic / adversary-vs-UIC policies (paper III-E) from the Hydra CLI.

Examples:
    python train.py                                   # RARL, paper settings, N_iter = 100
    python train.py experiment=smoke                  # tiny end-to-end run (~1 min)
    python train.py train=stochastic train.n_iter=500 seed=3
    python train.py -m train=rarl,stochastic train.n_iter=100,500 seed=0,1,2,3 \
        hydra/launcher=local                          # the paper's 16 + adversary runs
    python train.py train=adversary_vs_uic            # the evaluation adversary
    python train.py experiment=quick train.population=4   # four seeds side by side, ensembled
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from cz150_marl.config_store import register_configs

register_configs()  # the dataclass defaults that conf/ extends (cz150_marl.config_store)


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    from cz150_marl.training.config import run_config_from_dict
    from cz150_marl.training.rarl import Trainer

    data = OmegaConf.to_container(cfg, resolve=True)
    run_cfg = run_config_from_dict(data)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    if run_cfg.train.population > 1:  # members side by side, the best delivered
        from cz150_marl.training.population import train_population

        pop = train_population(data, run_dir)
        best = pop["members"][pop["winner"]]
        what = (f"the ensemble of {len(pop['members'])} members" if pop["policy"] == "ensemble"
                else f"member {pop['winner_dir']}")
        print(f"run directory: {run_dir}\ndelivered {what}; best member {pop['winner_dir']} "
              f"(best score {best['best_score']:.3f} at iteration {best['best_iteration']})")
        return best["final_path_error"]
    row = Trainer(run_cfg, run_dir).run()
    key = "rollout/aircraft/path_error_mean"
    value = float(row.get(key, row.get("rollout/adversary/path_error_mean", float("nan"))))
    print(f"run directory: {run_dir}\nfinal mean path error: {value:.3f} m")
    return value


if __name__ == "__main__":
    main()
