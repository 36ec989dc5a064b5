"""Training: run config (config), the RARL trainer (rarl), PPO updates (update), networks
(models) and checkpoint files (checkpoint).
"""
