"""Native vector envs: N simulated arms stepped together, their physics in one call per process.

``gym.make_vec("SoftArm-Reach-v0", num_envs=8)`` returns a
:class:`SoftArmVectorEnv` (each registered id names one as its
``vector_entry_point``). Every arm is a full :class:`~softarm_gym.envs.core.SoftArmEnv`
with its own backend, task, estimator, random stream and seed, so arm ``i``
follows exactly the trajectory of a single env made with the same arguments
and seed (``reset(seed=s)`` seeds arm ``i`` with ``s + i``, as Gymnasium's
``SyncVectorEnv``). A step runs in three phases:

1. per arm, in Python: check the action, run the outer loop and the 1 kHz drive
   units (compiled), write the period's moment sequence into shared buffers;
2. all arms at once: one ``mujoco.rollout`` call over the batch, on a pool of
   ``num_threads`` threads (MuJoCo releases the GIL), which is most of the time;
3. per arm: measurement, integrity check, estimator, task, observation.

Threads parallelize phase 2 only; phases 1 and 3 are a quarter to a third of a
step and hold the GIL. ``workers=W`` splits the arms over W processes (this one
and W - 1 children, each running the three phases for its share), which
parallelizes everything: on 2 cores ``workers=2`` with 16 arms gave 1.67x to 1.78x
the steps per second of one env, against about 1.5x for 2 threads
(``python -m softarm_gym.evaluation.speed``, docs/performance.md).

Autoreset: ``metadata["autoreset_mode"]`` is ``AutoresetMode.NEXT_STEP`` by
default (Gymnasium's convention: the step after an episode ends returns the
reset observation with reward 0 and ignores that arm's action);
``autoreset_mode=AutoresetMode.SAME_STEP`` resets in the same step and puts
``final_obs`` / ``final_info`` in the info (what Stable-Baselines3 expects, see
:mod:`softarm_gym.training.sb3`). Episodes are truncated after ``max_episode_steps``
(the registered value unless given), as ``gym.make``'s ``TimeLimit`` does.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import time
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softarm_gym.backend import Backend, BackendFault, BatchedBackend, PeriodBatch, SequentialBatch
from softarm_gym.control.calibration import ArmCalibration
from softarm_gym.envs.core import CurvatureEnv, PathTrackEnv, ReachEnv, SoftArmEnv

__all__ = [
    "merge_infos",
    "WorkerError",
    "ArmBatch",
    "SoftArmVectorEnv",
]


class WorkerError(RuntimeError):
    """A worker process of the vector env died or stopped answering; the others were shut down."""


class ArmBatch:
    """``num_arms`` simulated arms in this process, stepped in the three phases of the module docstring.

    The engine of :class:`SoftArmVectorEnv` (in its own process, or in each worker
    process). Results are per arm: observations ``(num_arms, O)``, rewards,
    terminations, truncations, and a list of per-arm info dicts.
    """

    def __init__(
        self,
        env_class: type[SoftArmEnv],
        num_arms: int,
        max_episode_steps: int | None,
        num_threads: int,
        autoreset_mode: AutoresetMode,
        env_kwargs: dict[str, Any],
        residual: float | dict[str, float] | None = None,
    ) -> None:
        self.envs: list[SoftArmEnv] = [env_class(**env_kwargs) for _ in range(num_arms)]
        self.num_arms = num_arms
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = autoreset_mode
        backends = [env.backend for env in self.envs]
        kind = type(backends[0])
        if issubclass(kind, BatchedBackend) and all(type(b) is kind for b in backends):
            self._batch: PeriodBatch = kind.batch(backends, num_threads)  # type: ignore[arg-type]
        else:
            self._batch = SequentialBatch(backends)
        space = self.envs[0].observation_space
        self._obs = np.zeros((num_arms, *(space.shape or ())), dtype=space.dtype)
        self._rewards = np.zeros(num_arms)
        self._terminations = np.zeros(num_arms, dtype=np.bool_)
        self._truncations = np.zeros(num_arms, dtype=np.bool_)
        self._needs_reset = np.zeros(num_arms, dtype=np.bool_)
        self._elapsed = np.zeros(num_arms, dtype=np.int64)
        self.residual = None if residual is None else self._residual(residual)
        self.residual_seconds = 0.0
        """Wall time this batch spent in the residual's classical half (its IK and outer loop)."""

    def _residual(self, scale: float | dict[str, float]) -> Any:
        """The residual rule over this batch's arms, each self-calibrating (as :class:`VecResidual`)."""
        from softarm_gym.control.classical import ClassicalPolicy
        from softarm_gym.control.residual import Residual

        for env in self.envs:
            env.set_calibration("auto")
        base = ClassicalPolicy(self.envs[0], calibration="env", stack="env")
        residual = Residual(base, scale, self.envs[0].action_space.shape[0])  # type: ignore[index]
        inner = self.envs[0].observation_space
        self._obs = np.zeros((self.num_arms, *(residual.observation_space(inner).shape or ())), dtype=inner.dtype)  # type: ignore[arg-type]
        return residual

    def reset(self, seeds: list[int | None], options: dict[str, Any] | None):
        infos = []
        obs = []
        for env, seed in zip(self.envs, seeds, strict=True):
            o, info = env.reset(seed=seed, options=options)
            obs.append(o)
            infos.append(info)
        self._obs[:] = self._augment(np.stack(obs), np.ones(self.num_arms, np.bool_), fresh=True)
        self._terminations[:] = False
        self._truncations[:] = False
        self._needs_reset[:] = False
        self._elapsed[:] = 0
        return self._obs.copy(), infos

    def _augment(self, obs: np.ndarray, starts: np.ndarray, fresh: bool = False) -> np.ndarray:
        """With a residual: the observations with the baseline's actions appended (``fresh``: all memory reset)."""
        if self.residual is None:
            return obs
        start = time.perf_counter()
        if fresh:
            self.residual.reset()
        augmented = self.residual.augment(obs, starts)
        self.residual_seconds += time.perf_counter() - start
        return augmented

    def step(self, actions: np.ndarray):
        if self.residual is not None:  # corrections -> the commands the arms run
            actions = self.residual.compose(actions)
        obs, rewards, terminations, truncations, infos = self._step(actions)
        if self.residual is not None:
            start = time.perf_counter()
            for i, info in enumerate(infos):  # an ended episode's last observation, with that arm's memory
                if "final_obs" in info:
                    info["final_obs"] = self.residual.augment_row(i, info["final_obs"])
            self.residual_seconds += time.perf_counter() - start
            self._obs[:] = self._augment(obs, terminations | truncations)
            obs = self._obs.copy()
        return obs, rewards, terminations, truncations, infos

    def _step(self, actions: np.ndarray):
        n = self.num_arms
        stepping = ~self._needs_reset if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.ones(n, np.bool_)
        clipped: list[np.ndarray] = [np.empty(0)] * n
        for i in map(int, np.flatnonzero(stepping)):  # phase 1: drive units and moment sequences
            clipped[i] = self.envs[i]._begin_step(actions[i])
            self._batch.begin(i)
        self._batch.run()  # phase 2: every arm's physics in one call
        infos: list[dict[str, Any]] = []
        raw = np.zeros((n, *self.envs[0].observation_space.shape), dtype=self._obs.dtype)  # type: ignore[misc]
        for i in range(n):  # phase 3: measurement, estimation, task
            if stepping[i]:
                result = self._finish(i, clipped[i])
            else:  # NEXT_STEP autoreset of an arm whose episode ended last step
                obs, info = self.envs[i].reset()
                self._elapsed[i] = 0
                result = (obs, 0.0, False, False, info)
            obs, self._rewards[i], self._terminations[i], self._truncations[i], info = result
            if self.autoreset_mode == AutoresetMode.SAME_STEP and (self._terminations[i] or self._truncations[i]):
                final = {"final_obs": obs, "final_info": info}
                obs, info = self.envs[i].reset()
                self._elapsed[i] = 0
                info = {**info, **final}
            raw[i] = obs
            infos.append(info)
        self._needs_reset = self._terminations | self._truncations
        if self.residual is None:
            self._obs[:] = raw
        return raw, self._rewards.copy(), self._terminations.copy(), self._truncations.copy(), infos

    def _finish(self, i: int, action: np.ndarray):
        env = self.envs[i]
        try:
            measurement = self._batch.end(i)
        except BackendFault as fault:
            result = env._fault_step(fault)
        else:
            result = env._end_step(action, measurement)
        self._elapsed[i] += 1
        truncated = self.max_episode_steps is not None and self._elapsed[i] >= self.max_episode_steps
        obs, reward, terminated, _, info = result
        return obs, reward, terminated, bool(truncated), info  # as TimeLimit: both may be True

    def call(self, name: str, args: tuple, kwargs: dict) -> list[Any]:
        results = []
        for env in self.envs:
            attr = getattr(env, name)
            results.append(attr(*args, **kwargs) if callable(attr) else attr)
        return results

    def set_attr(self, name: str, values: list[Any]) -> None:
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self._batch.close()


_SPIN_S = 0.005
"""How long a waiting process polls its pipe before it blocks, s, when there is a core
for every process. On virtual machines a blocked process's idle vCPU takes hundreds of
microseconds to wake (measured here: 0.36 ms to start a worker, 0.47 ms to get its
reply), a tenth of a step's work; polling through the short gaps between steps avoids
that. With more processes than cores polling would steal their time, so they block."""


_CLOSE_TIMEOUT_S = 5.0
"""How long close() waits for each worker to confirm before it is terminated (then killed)."""


def _recv(conn: Connection, spin: float, timeout: float | None = None) -> Any:
    """``conn.recv()``, polling for up to ``spin`` seconds before blocking (at most ``timeout``
    seconds in all when given: ``TimeoutError`` after that)."""
    deadline = time.perf_counter() + spin
    while spin and not conn.poll(0) and time.perf_counter() < deadline:
        pass
    if timeout is not None and not conn.poll(timeout):
        raise TimeoutError
    return conn.recv()


def _worker(conn: Connection, batch_args: tuple, spin: float) -> None:  # pragma: no cover - runs in the worker process
    """Serve one :class:`ArmBatch` over ``conn`` until told to close (or the parent goes away)."""
    try:
        batch = ArmBatch(*batch_args)
    except BaseException as error:  # report construction errors instead of dying silently
        conn.send(("error", error))
        return
    conn.send(("ok", None))
    try:
        while True:
            command, payload = _recv(conn, spin)
            try:
                if command == "step":
                    reply = batch.step(payload)
                elif command == "reset":
                    reply = batch.reset(*payload)
                elif command == "call":
                    reply = batch.call(*payload)
                elif command == "set_attr":
                    batch.set_attr(*payload)
                    reply = None
                elif command == "close":
                    batch.close()
                    conn.send(("ok", None))
                    return
                else:
                    raise ValueError(f"unknown worker command {command!r}")
            except Exception as error:
                conn.send(("error", error))
            else:
                conn.send(("ok", reply))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        batch.close()


class SoftArmVectorEnv(VectorEnv):
    """``num_envs`` simulated soft arms stepped together (see the module docstring).

    Args:
        num_envs: number of arms.
        env_class: the single-env class (a :class:`SoftArmEnv` subclass).
        max_episode_steps: truncation length (None: never truncate).
        workers: processes that step the arms, each a contiguous share of them:
            this one and ``workers - 1`` worker processes (1, the default: all arms
            here). With several cores, ``workers=2`` or more runs the per-arm Python
            work in parallel too, which threads cannot (the GIL); the results are
            identical either way.
        num_threads: physics threads per process; default ``cores // workers``
            (at most the arms per process; 1 rolls out on the calling thread).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``.
        residual: a residual env of that scale (:mod:`softarm_gym.control.residual`): every arm runs
            ``clip(a_c + scale * a, -1, 1)`` and observes its baseline action ``a_c`` appended, the
            self-calibrating classical controller of each process computing ``a_c`` for its own arms
            in one IK batch, beside the others (what :class:`~softarm_gym.training.sb3.VecResidual`
            does in the calling process, with the same numbers); the arms of a rig pool are calibrated
            once. Needs ``autoreset_mode=SAME_STEP``.
        context: multiprocessing start method of the workers (None: the platform's
            default, as ``AsyncVectorEnv``; ``"spawn"`` / ``"forkserver"`` need the
            ``if __name__ == "__main__":`` guard in the calling script).
        **env_kwargs: passed to every arm's ``env_class`` (e.g. ``control_mode``,
            ``noise``, ``randomize``, ``render_mode="rgb_array"``). ``backend``: ``"sim"``
            (default) or a callable that makes one :class:`~softarm_gym.backend.Backend` per arm;
            arms of a :class:`~softarm_gym.backend.BatchedBackend` step together, any other
            backend arm by arm (:class:`~softarm_gym.backend.SequentialBatch`), with the same
            results. With ``workers > 1`` they must pickle.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        env_class: type[SoftArmEnv] = ReachEnv,
        max_episode_steps: int | None = None,
        workers: int = 1,
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        context: str | None = None,
        worker_timeout: float = 120.0,
        residual: float | dict[str, float] | None = None,
        **env_kwargs: Any,
    ) -> None:
        for name, value in (
            ("num_envs", num_envs),
            ("workers", workers),
            ("num_threads", num_threads),
            ("max_episode_steps", max_episode_steps),
        ):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
                raise TypeError(f"{name} must be an int, got {value!r}")
        if not (isinstance(worker_timeout, (int, float)) and worker_timeout > 0):
            raise ValueError(f"worker_timeout must be a positive number of seconds, got {worker_timeout!r}")
        num_envs, workers = int(num_envs), int(workers)
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if not 1 <= workers <= num_envs:
            raise ValueError(f"workers must be in [1, num_envs={num_envs}], got {workers}")
        self.worker_timeout = float(worker_timeout)
        if isinstance(env_kwargs.get("backend"), Backend):
            raise ValueError(
                "each arm needs a backend of its own: pass a Backend class or a function that makes one "
                "(backend=MyBackend), not an instance"
            )
        if env_kwargs.get("render_mode") == "human":
            raise ValueError("the vector env renders rgb_array frames only")
        autoreset_mode = AutoresetMode(autoreset_mode)
        if autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode DISABLED is not supported; use NEXT_STEP or SAME_STEP")
        if residual is not None and autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("a residual vector env resets in the same step: pass autoreset_mode=SAME_STEP")
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got {max_episode_steps}")
        if num_threads is None:
            num_threads = max(1, (os.cpu_count() or 1) // workers)
        if int(num_threads) < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}")

        self.num_envs = num_envs
        self.workers = workers
        self._context = context
        self._spin = _SPIN_S if workers <= (os.cpu_count() or 1) else 0.0
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode}
        self.autoreset_mode = autoreset_mode
        self.render_mode = env_kwargs.get("render_mode")
        # Arms split into contiguous shares, one per process.
        bounds = np.linspace(0, num_envs, workers + 1).round().astype(int)
        self._shares = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
        self.num_threads = min(int(num_threads), max(s.stop - s.start for s in self._shares))
        args = [
            (
                env_class,
                s.stop - s.start,
                self.max_episode_steps,
                self.num_threads,
                autoreset_mode,
                env_kwargs,
                residual,
            )
            for s in self._shares
        ]
        self._conns: list[Connection] = []
        self._processes: list[mp.Process] = []
        # This process steps the first share itself while the worker processes step the others.
        self._start_workers(args[1:])
        try:
            self._local = ArmBatch(*args[0])
        except BaseException:
            self.close_extras()
            raise
        probe = self._local.envs[0]
        self.residual = self._local.residual
        self.pool_calibrations: list[ArmCalibration] = []
        """The rig pool's calibrations given to every arm (:meth:`calibrate_pool`)."""
        self.single_observation_space = probe.observation_space
        if self.residual is not None:
            self.single_observation_space = self.residual.observation_space(probe.observation_space)
            self.calibrate_pool()
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    # ------------------------------------------------------------ workers
    def _start_workers(self, args: list[tuple]) -> None:
        if not args:
            return
        context = mp.get_context(self._context)
        for batch_args in args:
            parent, child = context.Pipe()
            process = context.Process(  # type: ignore[attr-defined]
                target=_worker, args=(child, batch_args, self._spin), daemon=True
            )
            process.start()
            child.close()
            self._conns.append(parent)
            self._processes.append(process)
        try:
            self._gather()
        except BaseException:
            self._terminate()
            raise

    def _gather(self) -> list[Any]:
        """Each worker's reply, in order; a worker's exception is re-raised here. A worker that
        died or gives no reply within ``worker_timeout`` is named in the error, and every worker
        is shut down (the vector env cannot go on without one)."""
        replies, error = [], None
        for i, conn in enumerate(self._conns):
            try:
                status, payload = _recv(conn, self._spin, self.worker_timeout)
            except TimeoutError:  # before OSError, of which it is a subclass
                self._terminate()
                raise WorkerError(
                    f"vector env worker {i} (pid {self._processes[i].pid}) gave no reply in "
                    f"{self.worker_timeout} s (stopped or stuck); all workers shut down"
                ) from None
            except (EOFError, ConnectionError, OSError):
                self._terminate()
                raise WorkerError(
                    f"vector env worker {i} (pid {self._processes[i].pid}) died "
                    f"(exit code {self._processes[i].exitcode}); all workers shut down"
                ) from None
            if status == "error" and error is None:
                error = payload
            replies.append(payload)
        if error is not None:
            raise error
        return replies

    def _send(self, command: str, payloads: list[Any]) -> None:
        for i, (conn, payload) in enumerate(zip(self._conns, payloads, strict=True)):
            try:
                conn.send((command, payload))
            except (BrokenPipeError, ConnectionError, OSError):
                self._terminate()
                raise WorkerError(
                    f"vector env worker {i} (pid {self._processes[i].pid}) died "
                    f"(exit code {self._processes[i].exitcode}); all workers shut down"
                ) from None

    def _run_everywhere(self, command: str, local, payloads: list[Any]) -> list[Any]:
        """Send ``command`` to the workers, run ``local()`` here meanwhile, and return all
        results, this process's first. A worker's error is raised after every reply is in."""
        self._send(command, payloads[1:])
        try:
            mine = local()
        finally:
            remote = self._gather()
        return [mine, *remote]

    def _terminate(self) -> None:
        for process in self._processes:
            if process.is_alive():
                process.terminate()
            process.join(timeout=2)
            if process.is_alive():  # a stopped process keeps SIGTERM pending: SIGKILL acts at once
                process.kill()
                process.join(timeout=2)

    # ------------------------------------------------------------ episodes
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every arm (``seed``: None, an int ``s`` for seeds ``s + i``, or one per arm)."""
        obs, infos = self.reset_arms(seed=seed, options=options)
        return obs, merge_infos(infos)

    def reset_arms(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """:meth:`reset` with the infos as a list of per-arm dicts."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        payloads = [(seeds[s], options) for s in self._shares]
        replies = self._run_everywhere("reset", lambda: self._local.reset(*payloads[0]), payloads)
        # Per-arm infos travel as plain dicts (cheaper to pickle than batched arrays).
        return np.concatenate([r[0] for r in replies]), [info for r in replies for info in r[1]]

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = self.step_arms(actions)
        return obs, rewards, terminations, truncations, merge_infos(infos)

    def step_arms(self, actions):
        """:meth:`step` with the infos as a list of per-arm dicts (what per-env APIs such as
        Stable-Baselines3's ``VecEnv`` want; skips batching them)."""
        actions = self._check_actions(actions)
        payloads = [actions[s] for s in self._shares]
        replies = self._run_everywhere("step", lambda: self._local.step(payloads[0]), payloads)
        if len(replies) == 1:
            return replies[0]
        obs, rewards, terminations, truncations = (np.concatenate([r[k] for r in replies]) for k in range(4))
        return obs, rewards, terminations, truncations, [info for r in replies for info in r[4]]

    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(a))[:, 0]})
            raise ValueError(f"actions contain NaN or inf (arms {bad}); nothing was stepped")
        return a

    # ------------------------------------------------------------ the rest of the API
    def render(self) -> tuple[np.ndarray, ...] | None:
        """One rgb frame per arm (``render_mode="rgb_array"``), else None with a warning."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to make_vec()")
            return None
        return self.call("render")

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call a method (or read an attribute) of every arm's env."""
        payload = (name, args, kwargs)
        replies = self._run_everywhere("call", lambda: self._local.call(*payload), [payload] * self.workers)
        return tuple(x for r in replies for x in r)

    @property
    def residual_seconds(self) -> float:
        """Wall time this process spent in the residual's classical half (the workers' runs beside it)."""
        return self._local.residual_seconds

    def calibrate_pool(self, calibrations: list[ArmCalibration] | None = None) -> list[ArmCalibration]:
        """Calibrate each arm of the rig pool once (in this process) and give every arm those calibrations,
        so that under ``calibration="auto"`` no arm measures a pool arm again (a lab with several arms
        calibrates each once; :meth:`SoftArmEnv.calibrate_pool`). ``calibrations``: the pool's, made before
        (by another env of the same pool): given to every arm, nothing measured. Reset before stepping;
        returns the calibrations ([] without a pool)."""
        if calibrations is None:
            calibrations = self.envs[0].calibrate_pool()
        if calibrations:
            self.call("use_pool_calibrations", calibrations)
        self.pool_calibrations = list(calibrations)
        return self.pool_calibrations

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return self.call(name)

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | object) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"need {self.num_envs} values, got {len(values)}")
        payloads = [(name, list(values[s])) for s in self._shares]
        self._run_everywhere("set_attr", lambda: self._local.set_attr(*payloads[0]), payloads)

    @property
    def envs(self) -> list[SoftArmEnv]:
        """The envs of the arms stepped in this process (all of them with ``workers=1``)."""
        return self._local.envs

    def __del__(self) -> None:
        # Like AsyncVectorEnv: an env dropped without close() still stops its worker processes.
        if not getattr(self, "closed", True):
            try:
                self.close()
            except Exception:
                pass

    def close_extras(self, **kwargs: Any) -> None:
        if getattr(self, "_local", None) is not None:
            self._local.close()
            self._local = None  # type: ignore[assignment]
        for conn in self._conns:
            try:
                conn.send(("close", None))
                if conn.poll(_CLOSE_TIMEOUT_S):  # a stopped worker never answers: it is killed below
                    conn.recv()
            except (EOFError, BrokenPipeError, OSError):
                pass
            conn.close()
        self._terminate()
        self._conns, self._processes = [], []


def merge_infos(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-arm info dicts -> Gymnasium's vector info layout.

    The result equals folding ``VectorEnv._add_info`` over the arms: ``info[key]``
    an array over arms (the dtype of the first value for numbers and arrays, else
    an object array; ``final_obs`` always an object array), ``info["_" + key]``
    the mask of arms that have it, nested dicts recursively. ``_add_info`` builds
    a new mask array for every key of every arm; here each key is batched once.
    """
    n = len(infos)
    if n == 0:
        return {}
    first_keys = infos[0].keys()
    same_keys = all(info.keys() == first_keys for info in infos)  # the usual case: every key everywhere
    keys: dict[str, None] = dict.fromkeys(first_keys)
    if not same_keys:
        for info in infos:
            keys.update(dict.fromkeys(info))
    all_true = np.ones(n, np.bool_)
    out: dict[str, Any] = {}
    for key in keys:
        values = [info.get(key, _MISSING) for info in infos]
        everywhere = same_keys or all(key in info for info in infos)
        mask = all_true.copy() if everywhere else np.array([v is not _MISSING for v in values], np.bool_)
        first = next(v for v in values if v is not _MISSING)
        if key == "final_obs" or not isinstance(first, (dict, int, float, bool, np.number, np.ndarray)):
            array = np.full(n, None, dtype=object)
        elif isinstance(first, dict):
            out[key], out[f"_{key}"] = merge_infos([{} if v is _MISSING else v for v in values]), mask
            continue
        elif everywhere and isinstance(first, np.ndarray):
            if all(isinstance(v, np.ndarray) and v.shape == first.shape for v in values):
                out[key] = np.array(values, dtype=first.dtype)  # what np.stack gives, without its wrapper
            else:
                out[key] = np.stack(values).astype(first.dtype, copy=False)
            out[f"_{key}"] = mask
            continue
        elif everywhere:
            out[key], out[f"_{key}"] = np.array(values, dtype=type(first)), mask
            continue
        elif isinstance(first, np.ndarray):
            array = np.zeros((n, *first.shape), dtype=first.dtype)
        else:
            array = np.zeros(n, dtype=type(first))
        for i in np.flatnonzero(mask):
            array[i] = values[i]
        out[key], out[f"_{key}"] = array, mask
    return out


_MISSING = object()


def _per_task(env_class: type[SoftArmEnv]) -> Any:
    def make(num_envs: int, **kwargs: Any) -> SoftArmVectorEnv:
        """``SoftArmVectorEnv(num_envs, <env class>, **kwargs)``, as 0.1's per-task class did."""
        return SoftArmVectorEnv(num_envs, env_class, **kwargs)

    return make


_CurvatureVectorEnv = _per_task(CurvatureEnv)
_ReachVectorEnv = _per_task(ReachEnv)
_PathTrackVectorEnv = _per_task(PathTrackEnv)


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # the per-task vector classes of release 0.1

    return _compat.moved_name(__name__, name)
