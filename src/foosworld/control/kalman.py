"""A Kalman filter over the ball on the table: position and velocity, wall bounces, coasting.

State ``(X, Y, v_X, v_Y)`` in d_w and d_w/s, constant velocity between frames with white
acceleration noise (rolling friction, spin and small knocks are what it does not model).
Measurements are the ball's table position from eq. 18–21. Three things beyond the
textbook filter:

* **Wall bounces.** A prediction that crosses a side wall (Y = 0 or 1 for the ball's
  centre in the model's frame) is reflected: Y and v_Y change sign about the wall, and so
  do their covariances.
* **Kicks.** A measurement more than ``gate_sigma`` standard deviations from the
  prediction is a collision (a foosman or a wall the model does not know): the filter
  restarts from it, with the velocity the last two measurements give.
* **Coasting.** While the ball is hidden (under a foosman), :meth:`predict` carries it on
  for up to ``coast_s``; after that the filter forgets it.

:meth:`predict` to a later time is the latency compensation: the rods act on where the
ball is when the command takes effect, not where it was at the exposure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from foosworld.control.response import fold_into_width

_J = np.diag([1.0, -1.0, 1.0, -1.0])  # reflection about a side wall
_I4 = np.eye(4)
_I4.flags.writeable = False


@dataclass
class BallKalman:
    """Constant-velocity filter of the ball in table coordinates (d_w, d_w/s)."""

    meas_sigma_dw: float = 0.003  # ~2 mm on a 64 cm table: the ball's back-projection noise
    accel_sigma_dw_s2: float = 4.0  # unmodelled acceleration
    gate_sigma: float = 6.0
    coast_s: float = 0.5
    max_speed_dw_s: float = 25.0  # faster apparent jumps are misdetections (16 m/s on 64 cm)
    x: np.ndarray | None = field(default=None, init=False)
    P: np.ndarray = field(default_factory=lambda: np.eye(4), init=False)
    t_s: float = field(default=0.0, init=False)
    last_seen_s: float = field(default=-np.inf, init=False)
    _last_z: np.ndarray | None = field(default=None, init=False)
    _last_z_t: float = field(default=0.0, init=False)
    restarts: int = field(default=0, init=False)

    @property
    def alive(self) -> bool:
        return self.x is not None

    def reset(self) -> None:
        self.x, self._last_z = None, None

    def _start(self, z: np.ndarray, t_s: float, v: np.ndarray | None) -> None:
        self.x = np.array([z[0], z[1], 0.0, 0.0]) if v is None else np.array([z[0], z[1], v[0], v[1]])
        r2 = self.meas_sigma_dw**2
        sv = 0.5 if v is None else 0.3  # d_w/s
        self.P = np.diag([r2, r2, sv * sv, sv * sv])
        self.t_s = t_s

    @staticmethod
    def _propagate(
        x: np.ndarray, P: np.ndarray | None, dt: float, q: float
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """State and covariance ``dt`` later (a ``None`` covariance stays None: a prediction only)."""
        F = _I4.copy()
        F[0, 2] = F[1, 3] = dt
        x = F @ x
        if P is not None:
            P = F @ P @ F.T
            dt2, dt3, dt4 = dt * dt, dt**3, dt**4
            for i in (0, 1):
                P[i, i] += q * dt4 / 4
                P[i, i + 2] += q * dt3 / 2
                P[i + 2, i] += q * dt3 / 2
                P[i + 2, i + 2] += q * dt2
        y = x[1]
        folded = fold_into_width(float(y))
        if folded != y:  # bounced off a side wall (an odd number of times)
            odd = int(np.floor(y)) % 2 != 0
            x = x.copy()
            x[1] = folded
            if odd:
                x[3] = -x[3]
                if P is not None:
                    P = _J @ P @ _J
        return x, P

    def update(self, z_dw: np.ndarray, t_s: float) -> None:
        """Take a measured position (2,) d_w at time ``t_s`` (the frame's exposure)."""
        z = np.asarray(z_dw, float)
        if self.x is None or t_s - self.last_seen_s > self.coast_s:
            self._start(z, t_s, None)
        else:
            dt = max(t_s - self.t_s, 0.0)
            x, P = self._propagate(self.x, self.P, dt, self.accel_sigma_dw_s2**2)
            assert P is not None
            nu = z - x[:2]
            (s00, s01), (s10, s11) = (P[:2, :2] + np.eye(2) * self.meas_sigma_dw**2).tolist()
            S_inv = np.array([[s11, -s01], [-s10, s00]]) / (s00 * s11 - s01 * s10)  # 2×2: closed form
            d2 = float(nu @ S_inv @ nu)
            if d2 > self.gate_sigma**2:
                v = None
                if self._last_z is not None and t_s > self._last_z_t:
                    v = (z - self._last_z) / (t_s - self._last_z_t)
                    if np.linalg.norm(v) > self.max_speed_dw_s:  # a misdetection, not a ball
                        self.last_seen_s = t_s
                        return
                self.restarts += 1
                self._start(z, t_s, v)
            else:
                K = P[:, :2] @ S_inv
                self.x = x + K @ nu
                i_kh = _I4.copy()
                i_kh[:, :2] -= K  # I − K H with H = [I₂ 0]
                self.P = i_kh @ P
                self.t_s = t_s
        self.last_seen_s = t_s
        self._last_z, self._last_z_t = z, t_s

    def predict(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(position (2,), velocity (2,)) at ``t_s``, or None if there is no ball (lost or coasted out)."""
        if self.x is None or t_s - self.last_seen_s > self.coast_s:
            return None
        x, _ = self._propagate(self.x, None, max(t_s - self.t_s, 0.0), 0.0)
        return x[:2].copy(), x[2:].copy()
