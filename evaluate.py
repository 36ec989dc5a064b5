"""Evaluate trained controllers and baselines (paper IV): tables, figures, raw trial results.

Examples:
    python evaluate.py runs=[multirun/rarl,multirun/stochastic]          # + UIC, both conditions
    python evaluate.py runs=[outputs/rarl/train.n_iter=1000] baselines=[uic,zero]
    python evaluate.py runs=[/tmp/smoke] baselines=[zero] n_trials=20 compile=false \
        adversary.run=/tmp/smoke                 # quick check with a RARL run's own adversary
    python train.py train=adversary_vs_uic      # the evaluation adversary (found automatically)

Outputs go to the Hydra run directory (default ``outputs/evaluate/<date>``); see
:mod:`cz150_marl.evaluation.pipeline` for the layout.

"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from cz150_marl.config_store import register_configs

register_configs()  # the dataclass defaults that conf/ extends (cz150_marl.config_store)


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from cz150_marl.evaluation.config import eval_config_from_dict
    from cz150_marl.evaluation.pipeline import evaluate

    eval_cfg = eval_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, out_dir / "evaluate.yaml", resolve=True)
    evaluate(eval_cfg, out_dir)


if __name__ == "__main__":
    main()
