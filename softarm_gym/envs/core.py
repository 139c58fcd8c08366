"""Gymnasium environments for the planar soft arm: one env class = backend + task + control mode.

The three registered ids differ only in their task and default control mode:

========================  ===========================  ==================  =========
id                        task                         default action      steps
========================  ===========================  ==================  =========
``SoftArm-Curvature-v0``  segment-curvature tracking   piston set-points   360 (18 s)
``SoftArm-Reach-v0``      end-effector pose reach      curvature set-points 120 (6 s)
``SoftArm-PathTrack-v0``  end-effector pose path       curvature set-points 600 (30 s)
========================  ===========================  ==================  =========

Each has a ``-Rig-v0`` twin (``SoftArm-Reach-Rig-v0`` ...): the same env with
``realism="rig"``, the real arm's non-idealities (docs/realism.md). Reach and path
tracking also come in difficulty tiers, the ids to cite in results
(``SoftArm-Reach-Medium-v1``, ``SoftArm-PathTrack-Hard-Rig-v1`` ...; :class:`ReachEnv`),
and reach as a goal-conditioned env (``SoftArm-ReachGoal-Medium-v1``,
:mod:`softarm_gym.envs.goal`).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softarm_gym import _compat
from softarm_gym.arrays import checked_clip, concatenate_clipped
from softarm_gym.backend import Backend, BackendFault, Measurement, SimulationDiverged
from softarm_gym.control.calibration import ArmCalibration
from softarm_gym.control.stack import SEGMENT_CONTROLS, StackOptions
from softarm_gym.envs.actions import mapping_for
from softarm_gym.envs.options import CONTROL_MODES, RENDER_MODES, EnvOptions, reward_weights
from softarm_gym.envs.view import EnvView
from softarm_gym.params import SensorParams, SystemParams
from softarm_gym.realism import POOL_CALIBRATION_STREAM, ArmSource, RealismRanges, RigInstance, load_twin
from softarm_gym.tasks import ArmGeometry, ArmState, CurvatureTask, PathTask, ReachTask, Task
from softarm_gym.tasks.base import apply_weights

__all__ = ["SoftArmEnv", "CurvatureEnv", "ReachEnv", "PathTrackEnv", "CONTROL_MODES", "SEGMENT_CONTROLS"]


_MARKER_BOUND = 0.25  # m; the arm is 0.198 m long
_CURVATURE_BOUND = 60.0  # 1/m; the actuated range is about +-35
_INTEGRAL_BOUND = 2.0  # m s, rad s: the error_integral stops growing there (anti-windup)


def _use_twin(arm_kwargs: dict[str, Any], twin: RigInstance, path: str | Path) -> None:
    """A fitted twin's arm at every reset; a rig-grade twin on an ideal id switches realism on, saying so."""
    arm_kwargs.setdefault("rig_instance", twin)
    if twin.has_friction and "realism" not in arm_kwargs:
        warnings.warn(
            f"params={str(path)!r} is a rig-grade twin (it has friction): realism='rig' is switched on. "
            "The -Rig ids (SoftArm-Reach-Rig-v0, ...) do this without a warning.",
            stacklevel=2,
        )
        arm_kwargs["realism"] = "rig"
    elif twin.has_friction and arm_kwargs["realism"] != "rig":
        raise ValueError(f"params={str(path)!r} is a rig-grade twin (it has friction): it needs realism='rig'")


def _announce_compile() -> None:
    from softarm_gym import _jit, arrays
    from softarm_gym.control import loops
    from softarm_gym.physics import drive, sim

    _jit.announce_first_compile(
        drive._run_ticks,
        sim._period_moments,
        sim._read_and_measure,
        loops._integrity_kernel,
        loops._fused_kernel,
        loops._outer_pi_kernel,
        arrays.concatenate_clipped,
    )


_OPTION_KEYS = tuple(f.name for f in fields(EnvOptions))
_STACK_KEYS = tuple(f.name for f in fields(StackOptions))
_ARM_KEYS = ("realism", "randomize", "rig_instance", "rig_pool", "rig_pool_ideal", "realism_ranges")
"""The keywords of each group: ``gym.make(id, control_mode=..., realism=..., segment_control=...)``."""


def _take(kwargs: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    return {key: kwargs.pop(key) for key in keys if key in kwargs}


def _group(name: str, group: Any, kind: type, flat: dict[str, Any]) -> Any:
    """The group ``name=`` as given, or built from its keywords; both at once is an error."""
    if group is None:
        return kind(**flat)
    if not isinstance(group, kind):
        raise TypeError(f"{name} must be a {kind.__name__}, got {type(group).__name__}")
    if flat:
        raise ValueError(f"give {name}= or its keywords {sorted(flat)}, not both")
    return group


def make_backend(backend: Any, params: Any, noise: Any, control_period: float, realism: str = "ideal") -> Backend:
    """The env's ``backend`` argument as a Backend: an instance as it is, a factory called, ``"sim"`` built."""
    if not isinstance(backend, (Backend, str)) and callable(backend):
        backend = backend()  # a Backend class or factory: what the vector env gives each arm
        if not isinstance(backend, Backend):
            raise TypeError(f"the backend factory returned {type(backend).__name__}, not a Backend")
    if isinstance(backend, Backend):
        if params is not None:
            raise ValueError("params apply to the simulator; a Backend instance brings its own")
        return backend
    if backend != "sim":
        raise ValueError(
            f"backend must be 'sim', a Backend instance or a callable that makes one, got {backend!r} "
            "(for the rig use softarm_gym.envs.rig.make_rig_env)"
        )
    from softarm_gym.physics.sim import SimBackend

    params = params or SystemParams()
    if isinstance(noise, SensorParams):
        sensor = noise
    elif noise == "default":
        sensor = params.sensor
    elif noise == "noise_free":
        sensor = SensorParams.noise_free()
    else:
        raise ValueError(f"noise must be 'default', 'noise_free' or SensorParams, got {noise!r}")
    return SimBackend(replace(params, sensor=sensor), control_period=control_period, rig_model=realism == "rig")


class SoftArmEnv(gym.Env):
    """A planar six-segment soft arm (Marchese et al., ICRA 2014) driven by 12 fluidic drive cylinders.

    This class is the common machinery; use the registered ids (or
    :class:`CurvatureEnv`, :class:`ReachEnv`, :class:`PathTrackEnv`), whose
    docstrings describe their task. Everything below applies to all three.

    ## Timing
    One step is one control period (``control_period``, default 50 ms: the
    paper's 20 Hz outer loop and mocap rate). Inside it the backend runs the
    1 kHz inner piston PIDs and cylinders and 2 ms physics steps.

    ## Action space
    ``Box(-1, 1, (A,), float32)``, scaled inside by ``control_mode``:

    ============  ===  =====================================================
    control_mode  A    meaning of a_i in [-1, 1]
    ============  ===  =====================================================
    curvature     n    curvature set-point of segment i: a_i * curvature_limit
                       (1/m, default +-35); the built-in outer PI (four drive
                       states, Fig. 5) and the inner PIDs track it
    piston        2n   piston set-point (a+1)/2 * stroke (m, 0..0.05) of
                       cylinder i (order: agonist, antagonist per segment);
                       the inner PIDs track it
    voltage       2n   motor voltage a_i * 12 V held over the period (bypasses
                       the PIDs; simulation only)
    ============  ===  =====================================================

    Out-of-range actions are clipped to [-1, 1]; NaN or inf raise
    ``ValueError``; a wrong shape raises ``ValueError``.

    ## Observation space
    ``Box(low, high, (O,), float32)`` built only from what the real rig
    measures, in SI units, clipped to the bounds:

    ==========================  =====  ===========================================
    slice                       size   content
    ==========================  =====  ===========================================
    markers                     2n     marker 1..n positions (x, y) after the
                                       integrity check, m (marker 0 is the fixed base)
    curvatures                  n      estimated segment curvatures, 1/m
    pistons                     2n     piston position feedback, m
    task                        T      the task's part (see the task env)
    last action                 A      the previous action, in [-1, 1]
    error integral (option)     E      the time integral of the task's error since the reset
                                       (reach, path: dx, dy in m s, dtheta in rad s; clipped
                                       to +-2); ``error_integral=True`` only
    privileged (option)         3n     true curvatures (1/m) and channel
                                       pressures (kPa); ``privileged_obs=True`` only
    ==========================  =====  ===========================================

    ``obs_layout`` (an attribute) maps each name to its slice.

    ## Rewards
    The reward is the sum of the task's weighted terms; ``info["reward_terms"]``
    holds each term, and every weight is an env kwarg ``reward_<term>_weight``.

    ## Reset options
    ``reset(options=...)`` takes the task's options (:attr:`Task.reset_options`): the reach
    envs take ``{"target": (x, y, theta)}``, this episode's target pose. Any other key, or a
    bad value, raises ``ValueError`` before anything moves.

    ## Episode end
    Truncation by ``max_episode_steps`` (TimeLimit). A diverged simulation or
    a backend fault (on the rig: any safety stop) ends the episode with
    ``terminated=True``, ``info["fault"]`` (why) and ``info["diverged"]`` (True
    for a diverged simulation), the last valid observation and reward
    ``-divergence_penalty``.

    ## Arguments
    Every argument below is a keyword of the env and of ``gym.make``. They come in three groups,
    each a validated dataclass that may be given whole instead of its keywords (one or the other):
    ``options=`` (:class:`~softarm_gym.envs.options.EnvOptions`: ``control_mode``, ``control_period``,
    ``curvature_limit``, ``privileged_obs``, ``error_integral``, ``divergence_penalty``, ``render_mode``, ``width``,
    ``height``; its fields hold the defaults), ``arms=`` (:class:`~softarm_gym.realism.ArmSource`:
    ``realism``, ``randomize``, ``rig_instance``, ``rig_pool``, ``rig_pool_ideal``, ``realism_ranges``) and ``stack=``
    (:class:`~softarm_gym.control.stack.StackOptions`: ``segment_control``, ``calibration``,
    ``integrity``, ``estimator``, ``outer_gains``, ``gains``).

    * ``task``: a :class:`~softarm_gym.tasks.Task` (set by the registered ids).
    * ``control_mode``: ``"curvature"``, ``"piston"`` or ``"voltage"`` (the action mappings of
      :mod:`softarm_gym.envs.actions`).
    * ``backend``: ``"sim"`` (default), a :class:`~softarm_gym.backend.Backend`
      instance (e.g. the rig backend of :mod:`softarm_gym.hardware`), or a callable
      that makes one (a Backend subclass or a function; the vector env calls it once per arm).
    * ``params``: :class:`~softarm_gym.params.SystemParams` for the simulator, or the path of a
      parameter file (``SystemParams.save``) or of a fitted twin (``softarm-gym sysid``); a twin
      also brings its fitted rig instance, used at every reset (as ``rig_instance``) unless one
      is given. A rig-grade twin (with friction) on an ideal id switches ``realism="rig"`` on,
      with a warning.
    * ``noise``: ``"default"`` (0.2 mm, 1% dropouts), ``"noise_free"`` or a
      :class:`~softarm_gym.params.SensorParams`.
    * ``realism``: ``"ideal"`` (default: the paper's equations, nothing else) or
      ``"rig"``: the real arm's non-idealities (ball-transfer friction with
      stiction, elastomer hysteresis and creep, channel gain differences,
      marker offsets, mocap misregistration and latency; docs/realism.md).
      Under ``"rig"`` every reset draws a new rig instance from the ranges
      of :class:`~softarm_gym.realism.RealismRanges` with the env's seed.
    * ``rig_instance``: a :class:`~softarm_gym.realism.RigInstance` (or its dict
      or JSON file) to use at every reset instead of drawing one.
    * ``randomize``: width in [0, 1] of those draws (the one meaning of domain
      randomization here): every value is drawn within that fraction of its
      range around the nominal value. Default 1 for ``"rig"`` (the whole
      ranges), 0 for ``"ideal"`` (under ``"ideal"`` only the physical spread
      of the ideal model's own parameters is drawn).
    * ``realism_ranges``: the :class:`~softarm_gym.realism.RealismRanges` to draw
      from (default: the documented ranges around the fitted nominal rig).
    * ``rig_pool``: under ``"rig"``, a pool of this many rig instances drawn once (from a
      fixed stream of their own, ``default_rng([7, i])``: the same pool whatever the seed,
      and none of the shifted rigs of the benchmark); each reset picks one with the env's
      seed, and an auto-calibrating stack calibrates each arm once (a lab with that many
      arms). Default None: a new instance every reset.
    * ``rig_pool_ideal``: ideal arms added to that pool (every factor 1, every non-ideality off; default 0):
      a policy trained on both kinds of arm.
    * ``arms``: the six arguments above as one :class:`~softarm_gym.realism.ArmSource`
      (``ArmSource("rig", pool_size=8)``), which owns the draw; give one or the other.
    * ``segment_control``: the built-in estimator and outer loop (curvature
      mode; the estimate is in every observation). ``"default"``: the fused
      estimator and the feedforward of a static map; ``"paper"``: the paper's
      way, Alg. 1 from the markers and a pure PI (no map needed); ``"tuned"``:
      the default's structure with the gains of ``gains`` (the markers correct the
      map within a second: the strongest classical stack, what ``ClassicalPolicy``
      runs; docs/control.md).
    * ``gains``: the ``"tuned"`` stack's :class:`~softarm_gym.control.gains.ClassicalGains`
      or its file (default: the package's, tuned on training arms).
    * ``calibration``: the static map the ``"default"`` stack assumes:
      ``"nominal"`` (default: the design figure, 35 1/m at full stroke, not a
      measurement), ``"auto"`` (the env calibrates itself through its backend,
      :func:`softarm_gym.control.calibration.calibrate`, at the first reset and at
      every reset with a new rig instance: 72 s of arm time, about 0.6 s of
      CPU each), or an :class:`~softarm_gym.control.calibration.ArmCalibration` or
      its JSON file. The classical baseline sets ``"auto"`` unless given one.
    * ``control_period``: seconds per step (a multiple of the physics step).
    * ``curvature_limit``: curvature action scale, 1/m.
    * ``integrity``, ``estimator``, ``outer_gains``: parameters of the
      measurement check, the curvature estimator and the outer PI.
    * ``privileged_obs``: append simulator-only state to the observation.
    * ``error_integral``: append the time integral of the task's tracking error since the reset
      (:attr:`~softarm_gym.tasks.Task.error_features`), a memory for a stateless policy: what lets a
      residual act on an error that persists (``residual_memory_ppo``). ``error_integral_leak`` (1/s,
      default 0): it forgets at that rate, ``I <- (1 - leak dt) I + dt e``.
    * ``divergence_penalty``: reward magnitude on a fault (default 100).
    * ``render_mode``: ``"rgb_array"`` (top-down, headless with
      ``MUJOCO_GL=egl``) or ``"human"`` (MuJoCo viewer; needs a display);
      ``width``, ``height``: frame size in pixels (default 512 x 256: the camera frames the arm's
      half-plane workspace, y from -3 to 21 cm; a square frame shows table above and below).
    * ``reward_<term>_weight``: task reward weights.

    ## Version history
    * v0: initial release. ``realism``, ``rig_instance``, ``segment_control`` and
      ``calibration`` added with the defaults that keep v0 trajectories
      bit-identical; ``randomize`` became a width over the realism ranges
      (it was a +- spread of seven factors). The ``-Rig-v0`` ids are the
      same envs with ``realism="rig"``. ``params`` also takes a parameter
      file or a fitted twin (``softarm-gym sysid``); the env copies its task
      (a ``Task`` passed in is no longer changed); trajectories unchanged. ``rig_pool`` added
      (off by default); reset options (the reach target) added. The arguments grouped (``options``,
      ``arms``, ``stack``; every keyword kept) and ``backend`` as a factory added; ``segment_control="tuned"``
      and ``gains`` added (the default stays ``"default"``); trajectories unchanged. ``error_integral``,
      ``error_integral_leak`` and ``rig_pool_ideal`` added (off by default; trajectories unchanged).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(
        self,
        task: Task,
        options: EnvOptions | None = None,
        *,
        backend: str | Backend | Callable[[], Backend] = "sim",
        params: SystemParams | str | Path | None = None,
        noise: str | SensorParams = "default",
        arms: ArmSource | None = None,
        stack: StackOptions | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__()
        _announce_compile()
        if not isinstance(task, Task):
            raise TypeError(f"task must be a softarm_gym Task, got {type(task).__name__}")
        self.task = task = copy.deepcopy(task)  # the env owns its task: the caller's is never changed
        opts = _group("options", options, EnvOptions, _take(kwargs, _OPTION_KEYS))
        stack = _group("stack", stack, StackOptions, _take(kwargs, _STACK_KEYS))
        arm_kwargs = _take(kwargs, _ARM_KEYS)
        if arms is not None and not isinstance(arms, ArmSource):
            raise TypeError(f"arms must be an ArmSource, got {type(arms).__name__}")
        if arms is not None and arm_kwargs:
            raise ValueError(f"give the arm as arms= or as its keywords {sorted(arm_kwargs)}, not both")
        ArmSource(arm_kwargs.get("realism", "ideal"), arm_kwargs.get("randomize"))  # bad values fail first
        weights = reward_weights(kwargs)  # what is left: reward_<term>_weight, else an unexpected keyword
        self.control_mode: str = opts.control_mode or task.default_control_mode
        self.options = opts = replace(opts, control_mode=self.control_mode)
        if weights:
            task.weights = apply_weights(task.weights, weights)
        if isinstance(params, (str, Path)):
            path, (params, twin) = params, load_twin(params)
            if arms is None and twin is not None:
                _use_twin(arm_kwargs, twin, path)
        if params is not None and not isinstance(params, SystemParams):
            raise TypeError(f"params must be a SystemParams, a parameter file or None, got {type(params).__name__}")
        realism = arms.realism if arms is not None else arm_kwargs.get("realism", "ideal")
        self.backend = make_backend(backend, params, noise, opts.control_period, realism)
        self.arms = arms or ArmSource.from_env_kwargs(**arm_kwargs, n_segments=self.backend.n_segments)
        if self.arms.n_segments != self.backend.n_segments:
            raise ValueError(f"arms are for {self.arms.n_segments} segments; the backend has {self.backend.n_segments}")
        if self.arms.needs_simulator and not self.backend.supports_instances:
            raise ValueError("realism, rig_instance and randomize need the simulation backend")
        if self.arms.instance is not None:
            self.backend.apply_instance(self.arms.instance)  # in force from now: calibrate(env) sees it
        b = self.backend
        self.n = b.n_segments
        self.curvature_limit = float(opts.curvature_limit)
        self.divergence_penalty = float(opts.divergence_penalty)
        self.privileged_obs = opts.privileged_obs
        if self.privileged_obs and not b.privileged_state():
            raise ValueError("privileged_obs needs a backend with ground truth (the simulator)")
        self.error_integral = opts.error_integral
        self._integral_decay = 1.0 - opts.error_integral_leak * opts.control_period
        if self.error_integral and task.error_features is None:
            raise ValueError(f"error_integral needs a task with error features; {type(task).__name__} has none")
        self.geometry = ArmGeometry(b.n_segments, b.segment_length, b.base_angle, self.curvature_limit)
        task.configure(self.geometry)
        self.control = stack.build(b)
        self.rig_instance: RigInstance | None = None

        self.action_mapping = mapping_for(self.control_mode, self.curvature_limit)
        n_act = self.action_mapping.size(self.n)
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self._action_shape = (n_act,)
        space, self.obs_layout = self._build_observation_space(n_act)
        self.observation_space = space
        self._obs_low = space.low.astype(np.float64)
        self._obs_high = space.high.astype(np.float64)

        self.render_mode = opts.render_mode
        self.width, self.height = opts.width, opts.height
        self._view = EnvView(opts.render_mode, opts.width, opts.height)
        self._last_action = np.zeros(n_act)
        integral = self.obs_layout.get("error_integral", slice(0, 0))
        self._error_integral = np.zeros(integral.stop - integral.start)
        self._last_obs: np.ndarray | None = None
        self._state: ArmState | None = None
        self.last_measurement: Measurement | None = None
        """The backend's measurement of the last period, as it came (for logs: raw markers)."""
        self._steps = 0

    # ----------------------------------------------------------- building
    def set_calibration(self, calibration: str | ArmCalibration | Path) -> None:
        """The static map of the built-in estimator and outer loop: ``"nominal"``, ``"auto"``,
        an :class:`ArmCalibration` or a path to one (see the class docstring). Takes effect
        now (``"auto"``: at the next reset)."""
        self.control.set_calibration(calibration)

    def calibrate_pool(self) -> list[ArmCalibration]:
        """Calibrate every arm of the rig pool once, through the backend, arm ``i`` on the noise stream
        ``[POOL_CALIBRATION_STREAM, i]`` (so any env of the same pool makes the same calibrations); for
        :meth:`use_pool_calibrations`. The env must be reset after; [] without a pool."""
        from softarm_gym.control.calibration import calibrate

        made = []
        for i, arm in enumerate(self.arms.pool):
            self.backend.apply_instance(arm)
            made.append(calibrate(self.backend, rng=np.random.default_rng([POOL_CALIBRATION_STREAM, i])))
        if self.arms.pool:
            self.backend.apply_instance(self.rig_instance)
        return made

    def use_pool_calibrations(self, calibrations: list[ArmCalibration]) -> None:
        """Under ``calibration="auto"``, pool arm ``i`` gets ``calibrations[i]`` (from :meth:`calibrate_pool`)
        instead of being measured again by this env: a lab with several arms calibrates each once."""
        if len(calibrations) != len(self.arms.pool):
            raise ValueError(f"need one calibration per pool arm ({len(self.arms.pool)}), got {len(calibrations)}")
        for arm, calibration in zip(self.arms.pool, calibrations, strict=True):
            self.control.remember(arm, calibration)

    @property
    def calibration(self) -> ArmCalibration | None:
        """The static map in force."""
        return self.control.calibration

    @property
    def calibration_mode(self) -> str:
        """``"auto"`` while the env calibrates itself at resets, else ``"fixed"``."""
        return "auto" if self.control.auto_calibrate else "fixed"

    def set_segment_control(self, segment_control: str) -> None:
        """Switch the built-in estimator and outer loop (``"default"``, ``"paper"``, ``"tuned"``); the
        calibration in force stays. Takes effect now: call it between episodes."""
        self.control.set_mode(segment_control)

    @property
    def segment_control_mode(self) -> str:
        """``"default"`` or ``"paper"`` (the ``segment_control`` argument)."""
        return self.control.mode

    # The stack's parts, as attributes of the env since v0.
    @property
    def integrity(self):
        return self.control.integrity

    @property
    def estimator(self):
        return self.control.estimator

    @property
    def segment_control(self):
        return self.control.segment_control

    # The arm's realism, as attributes of the env since v0 (the ArmSource owns them).
    @property
    def realism(self) -> str:
        return self.arms.realism

    @property
    def randomize(self) -> float:
        return float(self.arms.width or 0.0)

    @property
    def realism_ranges(self) -> RealismRanges:
        return self.arms.ranges

    @property
    def fixed_instance(self) -> RigInstance | None:
        return self.arms.instance

    @property
    def rig_pool(self) -> tuple[RigInstance, ...]:
        return self.arms.pool

    def _build_observation_space(self, n_act: int):
        n = self.n
        t_low, t_high = self.task.observation_bounds()
        parts = [
            ("markers", np.full(2 * n, -_MARKER_BOUND), np.full(2 * n, _MARKER_BOUND)),
            ("curvatures", np.full(n, -_CURVATURE_BOUND), np.full(n, _CURVATURE_BOUND)),
            ("pistons", np.zeros(2 * n), np.full(2 * n, self.backend.stroke)),
            ("task", t_low, t_high),
            ("last_action", -np.ones(n_act), np.ones(n_act)),
        ]
        if self.error_integral:
            size = len(range(*self.task.error_features.indices(len(t_low))))  # type: ignore[union-attr]
            parts.append(("error_integral", np.full(size, -_INTEGRAL_BOUND), np.full(size, _INTEGRAL_BOUND)))
        if self.privileged_obs:
            parts.append(
                (
                    "privileged",
                    np.concatenate([np.full(n, -_CURVATURE_BOUND), np.full(2 * n, -50.0)]),
                    np.concatenate([np.full(n, _CURVATURE_BOUND), np.full(2 * n, 50.0)]),
                )
            )
        layout, start = {}, 0
        for name, low, _ in parts:
            layout[name] = slice(start, start + len(low))
            start += len(low)
        low = np.concatenate([p[1] for p in parts]).astype(np.float32)
        high = np.concatenate([p[2] for p in parts]).astype(np.float32)
        return spaces.Box(low, high, dtype=np.float32), layout

    # ------------------------------------------------------------ episodes
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.task.reset_options))
        if unknown:  # checked before anything moves
            known = list(self.task.reset_options) or "none"
            raise ValueError(f"unknown reset option(s) {unknown} for {type(self.task).__name__} (it takes: {known})")
        self.task.check_reset_options(**options)
        if self.backend.supports_instances:
            instance = self.arms.next(self.np_random)
            if instance is not None or self.rig_instance is not None:
                self.backend.apply_instance(instance)
            self.rig_instance = instance
        arm = self.rig_instance if self.rig_instance is not None else RigInstance.ideal(self.n)
        if self.control.auto_calibrate:  # through the backend on its own stream, then from rest
            self.control.calibrate_for(arm, lambda: np.random.default_rng(self.np_random.integers(2**63)))
        measurement = self.backend.reset(self.np_random)
        self.task.reset(self.np_random, self.geometry, **options)
        clean, curvatures = self.control.reset(measurement.markers, measurement.piston_positions)
        self._last_action = np.zeros(self._action_shape[0])
        self._error_integral[:] = 0.0
        self._steps = 0
        self.last_measurement = measurement
        self._state = self._arm_state(measurement, clean, curvatures)
        task_obs, _, info = self.task.evaluate(self._state, np.zeros_like(self._last_action))
        self._last_obs = self._observation(self._state, task_obs)
        info = {**info, "time": 0.0}
        if self.render_mode == "human":
            self.render()
        return self._last_obs.copy(), info

    def step(self, action):
        action = self._check_action(action)  # bad input raises and changes nothing
        try:
            self._command(action)
            measurement = self.backend.advance()
        except BackendFault as fault:  # every backend fault ends the episode (the rig is already safe)
            return self._fault_step(fault)
        return self._end_step(action, measurement)

    # The three parts of a step, for the package's native vector env (softarm_gym.envs.vector), which
    # runs _begin_step for every arm, advances all arms' physics at once, then _end_step.
    def _begin_step(self, action) -> np.ndarray:
        """Validate ``action`` and command the backend for the next period; returns the clipped action."""
        action = self._check_action(action)
        self._command(action)
        return action

    def _end_step(self, action: np.ndarray, measurement: Measurement):
        """Finish a step from the period's ``measurement``: estimate, evaluate the task, observe."""
        clean, curvatures = self.control.measure(measurement.markers, measurement.piston_positions)
        if not (
            np.isfinite(curvatures).all()
            and np.isfinite(clean).all()
            and np.isfinite(measurement.piston_positions).all()
        ):
            # e.g. coincident markers accepted again by the integrity check: never observe NaN
            reason = "non-finite measurement (markers, curvature estimate or piston feedback)"
            self.backend.safe_stop(reason)
            return self._fault_step(BackendFault(reason))
        self.last_measurement = measurement
        self._state = self._arm_state(measurement, clean, curvatures)
        task_obs, terms, info = self.task.evaluate(self._state, action - self._last_action)
        if self.error_integral:
            error = task_obs[self.task.error_features]
            self._error_integral = np.clip(
                self._integral_decay * self._error_integral + self.backend.control_period * error,
                -_INTEGRAL_BOUND,
                _INTEGRAL_BOUND,
            )
        self._last_action = action
        self._steps += 1
        self._last_obs = self._observation(self._state, task_obs)
        info.update(
            reward_terms=terms,
            time=self._state.time,
            rejected_markers=self.control.rejected_count,
            piston_targets=measurement.piston_targets,
            **measurement.extras,
        )
        if self.render_mode == "human":
            self.render()
        return self._last_obs.copy(), float(sum(terms.values())), False, False, info

    def _fault_step(self, fault: BackendFault):
        """The step result when the backend failed during the period (episode ends)."""
        if self._last_obs is None or self._state is None:
            raise RuntimeError("step() before reset()")
        info: dict[str, Any] = {
            "fault": str(fault),
            "diverged": isinstance(fault, SimulationDiverged),
            "time": self._state.time,
            "reward_terms": {},
        }
        return self._last_obs.copy(), -self.divergence_penalty, True, False, info

    begin_step = _compat.private_method("_begin_step")
    end_step = _compat.private_method("_end_step")
    fault_step = _compat.private_method("_fault_step")

    def _check_action(self, action) -> np.ndarray:
        a = np.asarray(action)
        if a.dtype.kind not in "biuf":
            raise ValueError(f"action must be real numbers, got dtype {a.dtype}")
        if a.dtype != np.float32 and a.dtype != np.float64:  # the kernel takes both as they are
            a = a.astype(np.float64)
        if a.shape != self._action_shape:
            raise ValueError(f"action must have shape {self._action_shape}, got {a.shape}")
        clipped = checked_clip(a, -1.0, 1.0)
        if clipped is None:
            raise ValueError(f"action contains NaN or inf: {a}")
        return clipped

    def _command(self, a: np.ndarray) -> None:
        self.action_mapping.apply(a, self.backend, self.control)

    def _arm_state(self, m: Measurement, clean: np.ndarray, curvatures: np.ndarray) -> ArmState:
        truth = self.backend.ground_truth()
        return ArmState(
            time=m.time,
            markers=clean,
            curvatures=curvatures,
            piston_positions=m.piston_positions,
            true_curvatures=None if truth is None else truth[0],
            true_markers=None if truth is None else truth[1],
        )

    def _observation(self, state: ArmState, task_obs: np.ndarray) -> np.ndarray:
        # The backend's and the task's arrays may come in any float dtype or layout; the kernel needs
        # contiguous float64 (markers and curvatures are this env's own, from the integrity check and estimator).
        parts: tuple[np.ndarray, ...] = (
            state.markers[1:].ravel(),
            state.curvatures,
            np.ascontiguousarray(state.piston_positions, dtype=np.float64),
            np.ascontiguousarray(task_obs, dtype=np.float64),
            self._last_action,
        )
        if self.error_integral:
            parts += (self._error_integral,)
        if self.privileged_obs:
            truth = self.backend.privileged_state()
            parts += (truth["curvatures"], truth["channel_pressures"] / 1e3)
        obs = np.empty(self._obs_low.shape[0], np.float32)
        if not concatenate_clipped(parts, self._obs_low, self._obs_high, obs):
            sizes = {name: p.shape for name, p in zip(self.obs_layout, parts, strict=False)}
            raise ValueError(f"observation parts have sizes {sizes}; the observation space needs {self.obs_layout}")
        return obs

    # ------------------------------------------------------------ queries
    @property
    def arm_state(self) -> ArmState | None:
        """The measured state at the last step (what the observation was built from)."""
        return self._state

    @property
    def curvature_setpoints(self) -> np.ndarray:
        """Curvature set-points of the last curvature-mode action, 1/m."""
        return self._last_action[: self.n] * self.curvature_limit

    # ------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to make()")
            return None
        return self._view.render(self)

    def close(self) -> None:
        self._view.close()
        self.backend.close()
        super().close()


class CurvatureEnv(SoftArmEnv):
    """``SoftArm-Curvature-v0``: segment-curvature tracking (paper Sec. V-A, Fig. 10-11).

    Every segment follows a reference curvature profile ``k_ref(t)``
    (``profile="random"``: a sinusoid per segment drawn each episode, centre in
    +-15 1/m, amplitude 0-8 1/m, period 4-12 s; ``"fig10"``: segment 2 tracks
    5 sin(2 pi t / 9) - 15, one cylinder active; ``"fig11"``: segment 4 tracks
    5 sin(2 pi t / 9), crossing zero; other segments 0).

    * Default action: piston set-points (``control_mode="piston"``): the policy
      replaces the paper's outer PI. With ``control_mode="curvature"`` the
      built-in PI tracks the commanded curvatures.
    * Task observation (3n): ``k_ref`` (1/m), ``k_ref - k`` (1/m), ``dk_ref/dt`` (1/(m s)).
    * Reward terms: ``curvature = -w mean_i |k_ref,i - k_i| / (5 1/m)`` (w = 1),
      ``action = -w |a_t - a_(t-1)|^2`` (w = 0.05).
    * Info: ``curvature_error`` (per segment, 1/m), ``curvature_error_rms``,
      and in simulation the ``true_`` versions.
    * Starting state: the depressurized rest (straight arm). Episode: 360 steps (18 s).
    """

    def __init__(self, profile="random", **kwargs) -> None:
        super().__init__(CurvatureTask(profile), **kwargs)


class ReachEnv(SoftArmEnv):
    """``SoftArm-Reach-v0`` and the tiered ``SoftArm-Reach-{Easy,Medium,Hard}-v1``: move a point of
    the arm to a target pose (paper Sec. V-B).

    Targets are the poses of the controlled point (default the end effector)
    for curvatures drawn uniformly in +-25 1/m, so they are reachable;
    ``target=(x, y, theta)`` fixes one, ``reset(options={"target": pose})`` sets one for an
    episode, ``point=(segment, s)`` picks another point along the arm (the paper controls
    "points along the arm").

    * Default action: curvature set-points (``control_mode="curvature"``).
    * Task observation (7): target ``(x, y, cos theta, sin theta)`` (m, -),
      pose error ``(dx, dy, dtheta)`` (m, m, rad wrapped to (-pi, pi]).
    * Reward terms: ``pos = -w e_pos / 1 cm`` (w = 1), ``rot = -w |e_rot| / 10 deg``,
      ``action = -w |a_t - a_(t-1)|^2`` (w = 0.05), ``success = w [within the tolerances]`` (w = 1).
    * Difficulty (``difficulty``): the tolerances and the rotation weight.

      ==========================  ==============  =========  ======================
      id                          position tol.   rot. tol.  rotation weight ``w``
      ==========================  ==============  =========  ======================
      ``SoftArm-Reach-v0``        5 mm            3 deg      0.5
      ``SoftArm-Reach-Easy-v1``   2 cm            -          0 (position only)
      ``SoftArm-Reach-Medium-v1`` 1 cm            5 deg      2.0
      ``SoftArm-Reach-Hard-v1``   5 mm            3 deg      5/3
      ==========================  ==============  =========  ======================

      A v1 tier's rotation weight makes its two tolerances cost the same
      (:mod:`softarm_gym.tasks.tiers`); cite the tiered id.
    * Info: ``pos_error_m``, ``rot_error_rad``, ``is_success`` (from the
      measured pose: the tip marker and the estimated curvatures), ``target``,
      and in simulation ``true_pos_error_m``, ``true_rot_error_rad``.
    * Starting state: the depressurized rest. Episode: 120 steps (6 s).

    ## Version history
    * v1: difficulty tiers (easy, medium, hard) with balanced rotation weights; each tier an id
      (and a ``-Rig-v1`` twin, and a goal-conditioned ``SoftArm-ReachGoal-<Tier>-v1``).
    * v0: initial release (the hard tolerances, rotation weight 0.5); unchanged.
    """

    def __init__(
        self, target=None, point=None, sample_range: float = 25.0, difficulty: str | None = None, **kwargs
    ) -> None:
        task = ReachTask(point=point, sample_range=sample_range, target=target, difficulty=difficulty)
        super().__init__(task, **kwargs)


class PathTrackEnv(SoftArmEnv):
    """``SoftArm-PathTrack-v0`` and ``SoftArm-PathTrack-{Easy,Medium,Hard}-v1``: follow a pose
    trajectory with the end effector (paper Sec. V-C).

    ``path="random"`` (default): a new random reachable path each episode
    (the tip poses of curvatures moving linearly between random waypoints:
    5 s at the first pose, three 7 s legs, 5 s hold); ``path="L"``: the paper's
    L-shaped path (5 s to A, 10 s a leg, 5 s hold; 30 s); or a ``PosePath``.

    * Default action: curvature set-points.
    * Task observation (15): current target ``(x, y, cos, sin)``, pose error
      ``(dx, dy, dtheta)``, and the targets 0.5 s and 1.0 s ahead (preview).
    * Reward terms: ``pos``, ``rot``, ``action`` as in the reach env; the v1 tiers
      weigh ``rot`` as the reach tiers do and add ``success = w [on track]`` (w = 1):
      within the tier's tolerances at this step (``info["is_success"]``).
    * Info: ``pos_error_m``, ``rot_error_rad``, ``target`` and the ``true_`` errors in simulation.
    * Starting state: the depressurized rest. Episode: 600 steps (30 s).
    * ``speed`` (default 1, at most 16): tracking at speed. The "random" and "L" paths run their legs this many
      times faster (a random path's 7 s legs in ``7 / speed`` s, the L path's 10 s in ``10 / speed`` s); the
      holds keep their 5 s, and a random path is the same path at every speed (the same draws). After the
      last knot the pose is held to the episode's end. An env kwarg rather than an id family: the ids, their
      reward and their default episode stay as they were, and one id covers every speed a study sweeps
      (``gym.make("SoftArm-PathTrack-Rig-v0", speed=4)``).

    ## Version history
    * ``speed`` (2026-12-24): new kwarg; ``speed=1`` is every id as before, bit for bit.
    * v1: difficulty tiers (``difficulty``; ids ``SoftArm-PathTrack-<Tier>-v1`` and ``-Rig-v1``):
      balanced rotation weight, an on-track success term and ``is_success``.
    * v0: initial release; unchanged.
    """

    def __init__(
        self, path="random", preview=(0.5, 1.0), difficulty: str | None = None, speed: float = 1.0, **kwargs
    ) -> None:
        super().__init__(PathTask(path, preview, difficulty=difficulty, speed=speed), **kwargs)
