"""The robot's true drive along the row and its (optionally noisy, drifting) wheel odometry.

The true trajectory is closed-form (a slow speed oscillation, a gentle lateral wander), so a
pose can be asked for at any stamp. Odometry is sampled at its own rate and integrates the true
displacements with a scale error, a heading random walk and twist noise; with those at zero the
odometry equals the true pose at every tick. The odometry frame is the field frame.
"""
from __future__ import annotations

import math

import numpy as np

from ..types import Pose2D
from .config import RobotConfig

__all__ = ["Trajectory", "Odometry"]

_SPEED_PERIOD = 9.0  # s, period of the speed oscillation


class Trajectory:
    """True pose of base_link in the field (= odom) frame: x along the rows, starting at x=0."""

    def __init__(self, config: RobotConfig, seed: int) -> None:
        self.config = config
        rng = np.random.default_rng([int(seed), 21])
        self._phi_v = float(rng.uniform(0, 2 * math.pi))
        self._psi = rng.uniform(0, 2 * math.pi, 2)
        self._k = 2 * math.pi / config.steering_wavelength

    def _x(self, t: float) -> tuple[float, float]:
        """Distance along x and its rate at time ``t`` since the start."""
        c = self.config
        w = 2 * math.pi / _SPEED_PERIOD
        a = c.speed_variation
        x = c.speed * t - c.speed * a / w * (math.cos(w * t + self._phi_v) - math.cos(self._phi_v))
        return x, c.speed * (1 + a * math.sin(w * t + self._phi_v))

    def _lateral(self, x: float) -> tuple[float, float, float]:
        """y(x), dy/dx, d2y/dx2 of the lateral wander."""
        amp, k = self.config.steering_amplitude, self._k
        p1, p2 = k * x + self._psi[0], 2.7 * k * x + self._psi[1]
        y = amp * (0.7 * math.sin(p1) + 0.3 * math.sin(p2))
        dy = amp * k * (0.7 * math.cos(p1) + 0.3 * 2.7 * math.cos(p2))
        ddy = -amp * k * k * (0.7 * math.sin(p1) + 0.3 * 2.7 * 2.7 * math.sin(p2))
        return y, dy, ddy

    def pose(self, stamp: float) -> Pose2D:
        """True pose and body twist at UNIX time ``stamp``."""
        t = stamp - self.config.start_time
        x, xdot = self._x(t)
        y, dy, ddy = self._lateral(x)
        return Pose2D(stamp, x, y, math.atan(dy), xdot * math.sqrt(1 + dy * dy), 0.0,
                      ddy / (1 + dy * dy) * xdot)


class Odometry:
    """Wheel odometry ticks at ``odom_rate``, generated in order and cached (deterministic)."""

    def __init__(self, trajectory: Trajectory, seed: int) -> None:
        self.trajectory = trajectory
        self.config = trajectory.config
        self._rng = np.random.default_rng([int(seed), 22])
        first = trajectory.pose(self.config.start_time)
        self._ticks: list[Pose2D] = [first]
        self._true_prev = first
        self._yaw_err = 0.0

    def stamp(self, n: int) -> float:
        return self.config.start_time + n / self.config.odom_rate

    def tick(self, n: int) -> Pose2D:
        """The n-th odometry sample (n >= 0)."""
        c = self.config
        while len(self._ticks) <= n:
            prev = self._ticks[-1]
            true = self.trajectory.pose(self.stamp(len(self._ticks)))
            dx, dy = true.x - self._true_prev.x, true.y - self._true_prev.y
            dist = math.hypot(dx, dy)
            if c.odom_yaw_drift > 0:
                self._yaw_err += float(self._rng.normal(0, c.odom_yaw_drift * math.sqrt(dist)))
            cs, sn = math.cos(self._yaw_err), math.sin(self._yaw_err)
            scale = 1.0 + c.odom_drift
            mx, my = scale * (cs * dx - sn * dy), scale * (sn * dx + cs * dy)
            vx, vy, wz = true.vx * scale, true.vy, true.wz
            if c.odom_noise > 0:
                nv = self._rng.normal(0, c.odom_noise, 3)
                vx += nv[0] * abs(true.vx)
                vy += nv[1] * abs(true.vx) * 0.1
                wz += nv[2] * max(abs(true.wz), 0.01)
            self._ticks.append(Pose2D(true.stamp, prev.x + mx, prev.y + my,
                                      true.yaw + self._yaw_err, vx, vy, wz))
            self._true_prev = true
        return self._ticks[n]

    def until(self, stamp: float) -> list[Pose2D]:
        """All ticks with stamps <= ``stamp``."""
        n = math.floor((stamp - self.config.start_time) * self.config.odom_rate + 1e-9)
        if n < 0:
            return []
        self.tick(n)
        return self._ticks[: n + 1]

    def at(self, stamp: float) -> Pose2D:
        """Odometry linearly interpolated at ``stamp`` (as a bag reader would do)."""
        f = (stamp - self.config.start_time) * self.config.odom_rate
        n = max(0, math.floor(f))
        a, b = self.tick(n), self.tick(n + 1)
        return Pose2D.interpolate(a, b, stamp)
