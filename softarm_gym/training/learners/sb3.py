"""What the Stable-Baselines3 learners share: a run of ``softarm-gym train`` at the request's budget,
the final policy in the pickle-free format, and :class:`~softarm_gym.policies.learned.LearnedPolicy`."""

from __future__ import annotations

import shlex
import shutil
from pathlib import Path
from typing import Any, ClassVar

from softarm_gym.learning import Learner, TrainRequest, learner, learner_names


class SB3Learner(Learner):
    """A learner that is ``softarm-gym train --algo <algorithm>`` plus :meth:`extra_arguments`."""

    algorithm: ClassVar[str]
    """The SB3 class (``"ppo"``, ``"sac"``): the ``--algo`` of ``softarm-gym train`` and its network family."""

    def arguments(self) -> list[str]:
        """What ``softarm-gym train --algo <name>`` adds to ``--algo <algorithm>`` (the residual's scale)."""
        return []

    def extra_arguments(self, request: TrainRequest) -> list[str]:
        """Training options of a leaderboard run beyond env, seed and budget (:meth:`arguments`, a rig pool)."""
        return self.arguments()

    def train(self, request: TrainRequest) -> Path:
        from softarm_gym.training.train import train

        run = Path(request.run_dir)
        if run.exists():  # resuming would unpickle a checkpoint from a folder anyone may have written
            print(f"{run.parent.name}: unfinished run found; training it again from the start (never unpickled)")
            shutil.rmtree(run)
        argv = [
            "--env", request.env_id, "--seed", str(request.seed), "--timesteps", str(request.budget),
            "--runs", str(run.parent), "--run-name", run.name, "--no-progress",
            "--eval-freq", str(10**12), "--checkpoint-freq", str(10**12),
            "--curve-points", str(int(request.options.get("curve_points", 0))),
        ]  # fmt: skip
        return train(self.algorithm, argv + self.extra_arguments(request))

    def policy(self, env: Any, run_dir: Path, name: str) -> Any:
        from softarm_gym.policies.learned import LearnedPolicy

        return LearnedPolicy(env, run_dir, name)

    def processes(self, request: TrainRequest) -> int:
        """The config's ``workers``: the processes that step the run's arms (the learner shares the first)."""
        from softarm_gym.training.runs import load_config

        assert self.config_table is not None, "an SB3 learner reads its hyperparameters from a config table"
        return int(load_config(request.env_id, self.config_table).get("workers", 1))

    def command(self, request: TrainRequest) -> str:
        argv = ["softarm-gym", "train", "--algo", self.algorithm, "--env", request.env_id]
        argv += ["--timesteps", str(request.budget), "--seed", str(request.seed), *self.extra_arguments(request)]
        return shlex.join(argv)


def sb3_learners() -> dict[str, SB3Learner]:
    """The registered learners that train through ``softarm-gym train`` (each one's module is imported)."""
    methods = {name: learner(name) for name in learner_names()}
    return {name: method for name, method in methods.items() if isinstance(method, SB3Learner)}
