"""Seeds x hyperparameter grid on Ray: ``softarm-gym sweep`` as a script.

    python train/sweep.py --env SoftArm-Reach-v0 --seeds 0 1 2 --timesteps 200000
    python train/sweep.py --grid learning_rate=3e-4,1e-3 --seeds 0 1 --address auto

Options and the results table: ``softarm-gym sweep --help`` (softarm_gym/training/sweep.py).
"""

import sys

from softarm_gym.training.sweep import main

if __name__ == "__main__":
    sys.exit(main())
