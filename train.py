"""Train RARL / stochastic / adversary-vs-UIC policies (paper III-E) from the Hydra CLI.

Examples:
    python train.py                                   # the robust recipe: 3 stages, 500 iterations
    python train.py recipe=single                     # one RARL run, N_iter = 100
    python train.py experiment=smoke                  # tiny end-to-end run (~1 min)
    python train.py train=stochastic train.n_iter=500 seed=3
    python train.py -m train=rarl,stochastic recipe=single train.n_iter=100,500 \
        seed=0,1,2,3 hydra/launcher=local             # the paper's 16 runs
    python train.py train=adversary_vs_uic            # the evaluation adversary
    python train.py experiment=quick train.population=4   # four seeds side by side, ensembled
    python train.py seed=3 train.n_iter=1000          # the robust recipe's three stages, 1000 its
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from cz150_marl.config_store import register_configs

register_configs()  # the dataclass defaults that conf/ extends (cz150_marl.config_store)


def compose(overrides) -> dict:
    """The plain config that ``python train.py <overrides>`` would train (a staged run's
    stages, cz150_marl.training.stages).
    """
    from hydra import compose as hydra_compose

    return OmegaConf.to_container(hydra_compose("config", overrides=list(overrides)),
                                  resolve=True)


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    from cz150_marl.training.config import run_config_from_dict
    from cz150_marl.training.stages import train_run

    data = OmegaConf.to_container(cfg, resolve=True)
    run_config_from_dict(data)  # every invalid value fails here, naming its key
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    result = train_run(data, run_dir, HydraConfig.get().overrides.task, compose)
    print(result["message"])
    return result["path_error"]


if __name__ == "__main__":
    main()
