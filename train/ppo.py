"""Train PPO (Stable-Baselines3) on a softarm env.

    python train/ppo.py --env SoftArm-Reach-v0 --timesteps 300000 --n-envs 2 --seed 0
    python train/ppo.py --env SoftArm-Reach-v0 --residual 0.1 ...   # learn corrections to the baseline
    python train/ppo.py --resume runs/SoftArm-Reach-v0__ppo__0__20261213-101500

Hyperparameters: train/configs/<env>.toml, table [ppo]. A run directory
holds everything needed to reproduce or resume it (see softarm_gym.training.runs):
config.json, last.zip (atomic checkpoint), best.zip, their VecNormalize
statistics, TensorBoard logs (tb/) and the evaluation history (eval/).
"""

import os

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from softarm_gym.training.runs import check_model_matches, make_train_eval_envs, prepare_run, standard_callbacks, train_parser


def main():
    args = train_parser(__doc__).parse_args()
    torch.set_num_threads(1)  # the env workers use the cores; a small MLP gains nothing from threads
    run_dir, config = prepare_run(args, "ppo")
    print(f"run directory: {run_dir}")
    train_env, eval_env = make_train_eval_envs(config, run_dir)

    if args.resume:
        train_env = VecNormalize.load(str(run_dir / "last_vecnormalize.pkl"), train_env)
        model = PPO.load(run_dir / "last.zip", env=train_env, device="cpu")
        check_model_matches(model, train_env, config, config["env_kwargs"].get("control_mode"))
        print(f"resuming at {model.num_timesteps} of {config['total_timesteps']} steps")
    else:
        hp = dict(config["hyperparameters"])
        policy_kwargs = hp.pop("policy_kwargs", {})
        # Observations mix metres, 1/m and radians: normalize them (statistics saved with the model).
        train_env = VecNormalize(train_env, norm_obs=True, norm_reward=True, gamma=hp.get("gamma", 0.99))
        model = PPO("MlpPolicy", train_env, seed=config["seed"], device="cpu", verbose=0,
                    tensorboard_log=str(run_dir / "tb"), policy_kwargs=policy_kwargs, **hp)
    eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)

    remaining = config["total_timesteps"] - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=standard_callbacks(args, run_dir, eval_env, config["n_envs"]),
                    progress_bar=not args.no_progress, reset_num_timesteps=not args.resume, tb_log_name="ppo")
    print(f"done: {model.num_timesteps} steps; checkpoint {run_dir / 'last.zip'}")
    train_env.close()
    eval_env.close()


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    main()
