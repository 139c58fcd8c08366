"""The rig as an env: the same registered ids and API, on a :class:`~softarm_gym.hardware.rig.RigBackend`.

from softarm_gym.envs.rig import make_rig_env
env = make_rig_env("SoftArm-Reach-v0", port="/dev/ttyACM0", markers=("127.0.0.1", 9870),
                   calibration="rig.json", log="run.mcap")
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

from softarm_gym.hardware.bus import ActuatorBus
from softarm_gym.hardware.calibration import Calibration
from softarm_gym.hardware.markers import MarkerSource
from softarm_gym.hardware.rig import RigBackend, RigConfig

__all__ = ["make_rig_env"]


def make_rig_env(
    env_id: str,
    port: str | ActuatorBus,
    markers: MarkerSource | tuple[str, int],
    calibration: Calibration | str | Path,
    config: RigConfig | None = None,
    log: str | Path | None = None,
    watchdog_clock: Callable[[], float] | None = None,
    **kwargs: Any,
) -> Any:
    """``gym.make(env_id, backend=RigBackend(...).connect())``: the same env API on the real rig.

    Rig settings come as ``config`` or as :class:`RigConfig` field names among ``kwargs``
    (``max_speed=0.02``, ...); the other kwargs go to the env. ``log``: record every reset and
    step to this MCAP file (:class:`~softarm_gym.envs.runlog.RunLogger`; the ``sysid`` extra).
    ``watchdog_clock``: see :class:`RigBackend`.
    """
    import gymnasium as gym

    rig_keys = {f.name for f in fields(RigConfig)}
    rig_kwargs = {k: kwargs.pop(k) for k in list(kwargs) if k in rig_keys}
    if rig_kwargs and config is not None:
        raise ValueError(f"give rig settings as config or as keywords, not both: {sorted(rig_kwargs)}")
    config = config if config is not None else RigConfig(**rig_kwargs)
    backend = RigBackend(port, markers, calibration, config, watchdog_clock=watchdog_clock)
    backend.connect()
    try:
        env = gym.make(env_id, backend=backend, **kwargs)
        if log is None:
            return env
        from softarm_gym.envs.runlog import RunLogger

        return RunLogger(env, log)
    except Exception:
        backend.close()  # releases the port and the marker socket; the actuators are off
        raise
