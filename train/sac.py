"""Train SAC (Stable-Baselines3) on a softarm env: ``softarm-gym train --algo sac`` as a script.

    python train/sac.py --env SoftArm-Reach-v0 --timesteps 300000 --n-envs 2 --seed 0
    python train/sac.py --resume runs/SoftArm-Reach-v0__sac__0__20261213-101500

Options and the run directory: ``softarm-gym train --help`` (softarm_gym/training/train.py);
hyperparameters: softarm_gym/training/configs/<env>.toml, table [sac].
"""

import os

from softarm_gym.training.train import train

if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    train("sac")
