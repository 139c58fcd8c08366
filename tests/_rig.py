"""What the rig tests share: an env on the emulator whose watchdog runs on a clock the test drives,
with timeouts that a loaded machine cannot trip (no test races the scheduler)."""

import weakref

from softarm_gym.envs.rig import make_rig_env

RIG_TEST_SETTINGS = {"marker_timeout": 1.0, "serial_timeout": 0.2, "write_timeout": 2.0, "reset_marker_wait": 3.0}
"""For tests that are not about timing: a starved emulator thread delays a marker frame or a
reply by far more than the rig's own 150 ms and 20 ms limits, and a descheduled test thread
spends a write's 250 ms (pyserial times a write in wall time)."""


def rig_bus(emulator, **kwargs):
    """A :class:`JrkBus` on the emulator with the test timeouts unless the test sets them."""
    from softarm_gym.hardware.bus import JrkBus

    kwargs.setdefault("timeout", RIG_TEST_SETTINGS["serial_timeout"])
    kwargs.setdefault("write_timeout", RIG_TEST_SETTINGS["write_timeout"])
    return JrkBus(emulator.port, emulator.devices, **kwargs)


class ManualClock:
    """A clock that moves only when the test advances it. As the watchdog's clock, a step that a
    loaded machine stretches to 300 ms never trips it, and a test that needs it to fire says so by
    advancing the clock instead of sleeping past a timeout."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def make_env(emulator, markers, env_id="SoftArm-Reach-v0", **kwargs):
    """``make_rig_env`` on the emulator: a :class:`ManualClock` watchdog unless ``watchdog_clock`` is
    given, and :data:`RIG_TEST_SETTINGS` unless the test sets those fields or a ``config``."""
    kwargs.setdefault("watchdog_clock", ManualClock())
    if "config" not in kwargs:
        kwargs = {**RIG_TEST_SETTINGS, **kwargs}
    env = make_rig_env(env_id, emulator.port, markers, emulator.true_calibration, **kwargs)
    _OPEN.append(weakref.ref(env))
    return env


_OPEN: list[weakref.ReferenceType] = []


def close_rig_envs() -> None:
    """Closes every env :func:`make_env` made that is still alive (closing twice is harmless)."""
    while _OPEN:
        env = _OPEN.pop()()
        if env is not None:
            env.close()
