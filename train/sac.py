"""Train SAC (Stable-Baselines3) on a softarm env.

    python train/sac.py --env SoftArm-Reach-v0 --timesteps 100000 --n-envs 2 --seed 0
    python train/sac.py --resume runs/SoftArm-Reach-v0__sac__0__20261213-101500

Hyperparameters: train/configs/<env>.toml, table [sac]. The run directory
layout is the same as PPO's; a resumed SAC run also restores its replay
buffer (replay_buffer.pkl, saved at the end of every run).
"""

import os

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecNormalize

from softarm_gym.training.runs import check_model_matches, make_train_eval_envs, prepare_run, standard_callbacks, train_parser


def main():
    args = train_parser(__doc__).parse_args()
    torch.set_num_threads(1)
    run_dir, config = prepare_run(args, "sac")
    print(f"run directory: {run_dir}")
    train_env, eval_env = make_train_eval_envs(config, run_dir)

    if args.resume:
        train_env = VecNormalize.load(str(run_dir / "last_vecnormalize.pkl"), train_env)
        model = SAC.load(run_dir / "last.zip", env=train_env, device="cpu")
        check_model_matches(model, train_env, config, config["env_kwargs"].get("control_mode"))
        if (run_dir / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(run_dir / "replay_buffer.pkl")
        print(f"resuming at {model.num_timesteps} of {config['total_timesteps']} steps")
    else:
        hp = dict(config["hyperparameters"])
        policy_kwargs = hp.pop("policy_kwargs", {})
        # SAC: normalize observations only; its entropy tuning expects raw reward scales.
        train_env = VecNormalize(train_env, norm_obs=True, norm_reward=False)
        model = SAC("MlpPolicy", train_env, seed=config["seed"], device="cpu", verbose=0,
                    tensorboard_log=str(run_dir / "tb"), policy_kwargs=policy_kwargs, **hp)
    eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)

    remaining = config["total_timesteps"] - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=standard_callbacks(args, run_dir, eval_env, config["n_envs"]),
                    progress_bar=not args.no_progress, reset_num_timesteps=not args.resume, tb_log_name="sac")
    model.save_replay_buffer(run_dir / "replay_buffer.pkl")
    print(f"done: {model.num_timesteps} steps; checkpoint {run_dir / 'last.zip'}")
    train_env.close()
    eval_env.close()


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    main()
