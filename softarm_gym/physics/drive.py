"""Fluidic drive units (paper Sec. II-B, Eqs. 1-4): motor controller + linear actuator + cylinder.

Per cylinder the state is ``[x, v, P1, P2]``: piston displacement (m), piston
velocity (m/s), channel gauge pressure (Pa) and cylinder gauge pressure (Pa);
the input is the motor voltage ``e_in`` (V). With Eqs. 1 and 4 combined::

    x'  = v
    v'  = (gamma/R_m (e_in - p v) - A_p P2) / m_p
    P1' = (P2 - P1) / (R_t (C_a + C_c))          [- P1 / (R_leak (C_a + C_c))]
    P2' = (A_p v + (P1 - P2) / R_t) / C_c

(The paper's matrix form, Eq. 5, prints x2 in the state vector where the
velocity belongs; this is the consistent 4-state form.) The motor pole is near
-1.27e4 1/s, far too stiff for explicit Euler at 1 ms, so the linear dynamics
are discretized exactly: zero-order hold on the voltage via the matrix
exponential. Applied per tick on top: voltage saturation, and hard stops at
``x = 0`` and ``x = stroke`` that stop the piston while conserving the fluid
volume (see :meth:`DriveBank.run_voltages`).

Each drive unit also holds its motor controller's position PID (the jrk runs
it at 1 kHz on the rig): ``u = kp e + ki I - kd dy/dt``, saturated at
+-output_limit, derivative on the measurement (no kick on set-point steps),
conditional integration as anti-windup (the integrator holds while the output
saturates in the direction of the error), optional feedback quantization.

The tick loop is compiled with numba: 12 units x 50 ticks a control period
would otherwise cost milliseconds of per-tick numpy overhead.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from softarm_gym.params import CylinderParams, PIDGains

__all__ = ["continuous_matrices", "zoh", "quantize", "DriveBank"]

Array = NDArray[np.float64]

X, V, P1, P2 = range(4)  # state row indices


def continuous_matrices(params: CylinderParams) -> tuple[Array, Array]:
    """Continuous-time ``(A, B)`` with ``d/dt [x, v, P1, P2] = A s + B e_in``."""
    c = params
    motor_gain = c.force_constant / c.motor_resistance  # N/V
    c1 = c.channel_compliance + c.fluid_compliance
    A = np.zeros((4, 4))
    A[X, V] = 1.0
    A[V, V] = -motor_gain * c.back_emf / c.piston_mass
    A[V, P2] = -c.piston_area / c.piston_mass
    A[P1, P1] = -1.0 / (c.tube_resistance * c1) - 1.0 / (c.leak_resistance * c1)
    A[P1, P2] = 1.0 / (c.tube_resistance * c1)
    A[P2, V] = c.piston_area / c.fluid_compliance
    A[P2, P1] = 1.0 / (c.fluid_compliance * c.tube_resistance)
    A[P2, P2] = -1.0 / (c.fluid_compliance * c.tube_resistance)
    B = np.zeros(4)
    B[V] = motor_gain / c.piston_mass
    return A, B


def zoh(A: Array, B: Array, dt: float) -> tuple[Array, Array]:
    """Exact discretization with the input held over ``dt`` (augmented matrix exponential)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = B
    E = expm(M * dt)
    return E[:n, :n].copy(), E[:n, n].copy()


def quantize(value: ArrayLike, full_scale: float, bits: int | None) -> Array:
    """Round ``value`` in ``[0, full_scale]`` to a ``bits``-bit reading (None: unchanged)."""
    value = np.asarray(value, dtype=float)
    if bits is None:
        return value
    step = full_scale / ((1 << bits) - 1)
    return np.rint(np.clip(value, 0.0, full_scale) / step) * step


@numba.njit(cache=True)
def _run_ticks(
    state, integral, last, command, use_pid, ticks, Ad, Bd, Ad_locked, gains, limits, p1_out, volts_out
):  # pragma: no cover - compiled
    """Advance every unit ``ticks`` ticks in place (see DriveBank for the model);
    returns False, changing nothing, if a command is not finite."""
    for j in range(command.shape[0]):
        if not math.isfinite(command[j]):
            return False
    kp, ki, kd, h, u_limit, q_step = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    v_max, stroke, motor_gain, back_emf, area, c_fluid = (
        limits[0],
        limits[1],
        limits[2],
        limits[3],
        limits[4],
        limits[5],
    )
    # The matrices as scalars: the compiler cannot keep array entries in registers
    # across the p1_out stores (it cannot rule out that they alias).
    a00, a01, a02, a03 = Ad[0, 0], Ad[0, 1], Ad[0, 2], Ad[0, 3]
    a10, a11, a12, a13 = Ad[1, 0], Ad[1, 1], Ad[1, 2], Ad[1, 3]
    a20, a21, a22, a23 = Ad[2, 0], Ad[2, 1], Ad[2, 2], Ad[2, 3]
    a30, a31, a32, a33 = Ad[3, 0], Ad[3, 1], Ad[3, 2], Ad[3, 3]
    b0, b1, b2, b3 = Bd[0], Bd[1], Bd[2], Bd[3]
    l00, l01, l10, l11 = Ad_locked[0, 0], Ad_locked[0, 1], Ad_locked[1, 0], Ad_locked[1, 1]
    # Ticks outer, units inner: the units are independent, so the processor overlaps
    # their updates instead of waiting on one unit's chain of dependent ticks.
    xs, vs, p1s, p2s = state[0].copy(), state[1].copy(), state[2].copy(), state[3].copy()
    us = command.copy()
    for t in range(ticks):
        for j in range(xs.shape[0]):
            x, v, p1, p2, u = xs[j], vs[j], p1s[j], p2s[j], us[j]
            if use_pid[j]:
                y = x
                if q_step > 0.0:
                    y = np.rint(min(max(x, 0.0), stroke) / q_step) * q_step
                err = command[j] - y
                rate = (y - last[j]) / h
                trial = integral[j] + err * h
                u = kp * err + ki * trial - kd * rate
                if not (abs(u) > u_limit and u * err > 0.0):  # saturated in the error's direction
                    integral[j] = trial
                u = min(max(kp * err + ki * integral[j] - kd * rate, -u_limit), u_limit)
                last[j] = y
            u = min(max(u, -v_max), v_max)
            force = motor_gain * (u - back_emf * v) - area * p2
            if (x <= 0.0 and force <= 0.0) or (x >= stroke and force >= 0.0):
                # resting on a stop and pushed into it: only the pressures evolve
                v = 0.0
                p1, p2 = l00 * p1 + l01 * p2, l10 * p1 + l11 * p2
            else:
                nx = a00 * x + a01 * v + a02 * p1 + a03 * p2 + b0 * u
                nv = a10 * x + a11 * v + a12 * p1 + a13 * p2 + b1 * u
                n1 = a20 * x + a21 * v + a22 * p1 + a23 * p2 + b2 * u
                n2 = a30 * x + a31 * v + a32 * p1 + a33 * p2 + b3 * u
                stop = min(max(nx, 0.0), stroke)
                if stop != nx:
                    # crossed a stop: park there and remove the volume not displaced
                    n2 -= area * (nx - stop) / c_fluid
                    nx, nv = stop, 0.0
                x, v, p1, p2 = nx, nv, n1, n2
            xs[j], vs[j], p1s[j], p2s[j], us[j] = x, v, p1, p2, u
            p1_out[t, j] = p1
    state[0], state[1], state[2], state[3] = xs, vs, p1s, p2s
    volts_out[:] = us
    return True


class DriveBank:
    """``n`` identical drive units advanced together in ticks of ``gains.period``.

    State: ``state`` is ``(4, n)`` (rows x, v, P1, P2); the PID memory is
    ``integral`` (m s) and ``last_feedback`` (m). All units start at rest:
    piston at x = 0, both volumes at ambient (zero gauge) pressure.
    """

    def __init__(self, params: CylinderParams, gains: PIDGains, n: int) -> None:
        if n < 1:
            raise ValueError(f"need at least one drive unit, got n={n}")
        self.params = params
        self.gains = gains
        self.n = n
        self.dt = gains.period
        A, B = continuous_matrices(params)
        self._Ad, self._Bd = zoh(A, B, self.dt)
        # With the piston held at a stop (v = 0) only the two pressures evolve.
        self._Ad_locked, _ = zoh(A[P1:, P1:], np.zeros(2), self.dt)
        q_step = 0.0 if gains.feedback_bits is None else params.stroke / ((1 << gains.feedback_bits) - 1)
        self._gains = np.array([gains.kp, gains.ki, gains.kd, gains.period, gains.output_limit, q_step])
        self._limits = np.array(
            [
                params.max_voltage,
                params.stroke,
                params.force_constant / params.motor_resistance,
                params.back_emf,
                params.piston_area,
                params.fluid_compliance,
            ]
        )
        self._all_pid = np.ones(n, np.bool_)
        self.state = np.zeros((4, n))
        self.integral = np.zeros(n)
        self.last_feedback = np.zeros(n)
        self.last_voltages = np.zeros(n)

    def reset(self) -> None:
        """Every unit to rest (x = 0, v = 0, depressurized) and its PID memory cleared."""
        self.state[:] = 0.0
        self.integral[:] = 0.0
        self.last_feedback[:] = 0.0
        self.last_voltages[:] = 0.0

    # ------------------------------------------------------------ readings
    @property
    def position(self) -> Array:
        """Piston displacements x, m, shape (n,)."""
        return self.state[X]

    @property
    def velocity(self) -> Array:
        """Piston velocities v, m/s, shape (n,)."""
        return self.state[V]

    @property
    def channel_pressure(self) -> Array:
        """Channel gauge pressures P1, Pa, shape (n,)."""
        return self.state[P1]

    @property
    def cylinder_pressure(self) -> Array:
        """Cylinder gauge pressures P2, Pa, shape (n,)."""
        return self.state[P2]

    def feedback(self) -> Array:
        """The position feedback the motor controllers read, m (quantized if configured); a new array."""
        if self.gains.feedback_bits is None:
            return self.position.copy()  # not a view of the state, which the next period overwrites
        return quantize(self.position, self.params.stroke, self.gains.feedback_bits)

    # ------------------------------------------------------------ dynamics
    def run_pid(self, targets: ArrayLike, ticks: int) -> Array:
        """Track piston ``targets`` (m) for ``ticks`` ticks; returns the P1 history, Pa, ``(ticks, n)``."""
        return self._run(np.asarray(targets, dtype=float), self._all_pid, ticks)

    def run_voltages(self, voltages: ArrayLike, ticks: int) -> Array:
        """Hold motor ``voltages`` (V, saturated) for ``ticks`` ticks; returns the P1 history, Pa.

        Hard stops: a piston resting on a stop and pushed into it stays there
        (only the pressures evolve). A piston that crosses a stop during a tick
        is put back on the stop with v = 0, and the fluid volume it did not
        actually displace is taken out of the cylinder pressure, so that the
        volume balance ``A_p x = (C_a + C_c) P1 + C_c P2`` still holds.
        The PID is bypassed; its memory follows the feedback so that a later
        switch back to :meth:`run_pid` starts without a derivative kick.
        """
        history = self._run(np.asarray(voltages, dtype=float), ~self._all_pid, ticks)
        self.integral[:] = 0.0
        self.last_feedback[:] = self.feedback()
        return history

    def run_mixed(self, targets, enabled, ticks: int) -> Array:
        """Units with ``enabled`` track their ``targets`` (m); the others have their motor off
        (0 V: the motor brakes through its back-emf; a jrk after Motor Off). Returns the P1 history."""
        enabled = np.asarray(enabled, dtype=np.bool_)
        command = np.where(enabled, np.asarray(targets, dtype=float), 0.0)
        history = self._run(command, enabled, ticks)
        self.integral[~enabled] = 0.0
        self.last_feedback[~enabled] = self.feedback()[~enabled]
        return history

    def _run(self, command: Array, use_pid: NDArray[np.bool_], ticks: int) -> Array:
        if ticks < 1:
            raise ValueError(f"ticks must be >= 1, got {ticks}")
        history = np.empty((ticks, self.n))
        if command.shape != (self.n,) or not _run_ticks(
            self.state,
            self.integral,
            self.last_feedback,
            command,
            use_pid,
            ticks,
            self._Ad,
            self._Bd,
            self._Ad_locked,
            self._gains,
            self._limits,
            history,
            self.last_voltages,
        ):
            raise ValueError(f"drive command must be {self.n} finite values, got {command!r}")
        return history
