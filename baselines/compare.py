"""The main job: the paper's classical controller against learned and random policies on the
fixed benchmark suite (``softarm-gym compare`` as a script).

    python baselines/compare.py                      # classical vs the shipped PPO policy vs random
    python baselines/compare.py --quick              # reduced counts, about a minute
    python baselines/compare.py --policies classical runs/SoftArm-Reach-v0__ppo__0__... random

Options: ``softarm-gym compare --help`` (softarm_gym/evaluation/compare.py).
"""

from softarm_gym.evaluation.compare import main

if __name__ == "__main__":
    main()
