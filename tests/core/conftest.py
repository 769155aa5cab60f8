"""Shared fixtures of the core tests: a single pendulum whose dynamics are known in closed form."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from core.robots import RobotModel, from_urdf

# One revolute joint about y at the origin; the link is a point-ish mass m at (l, 0, 0) in the
# link frame, with a small rotational inertia I_c about its centre of mass.
#
# Rotating (l, 0, 0) by q about +y gives (l cos q, 0, -l sin q): the height is z = -l sin q, so the
# potential is V = -m g l sin q and the generalised gravity is dV/dq = -m g l cos q. A single joint
# has a constant inertia and no Coriolis term, hence
#     tau(q, qd, qdd) = (I_c + m l^2) qdd - m g l cos q.
# Gravity pulls towards increasing q; holding the arm takes |tau| = m g l cos q, largest at q = 0.
PENDULUM_MASS = 1.0  # kg
PENDULUM_LENGTH = 0.5  # m
PENDULUM_IC = 1e-4  # kg m^2, about the y axis through the centre of mass
GRAVITY = 9.81  # m/s^2, Pinocchio's default

PENDULUM_URDF = f"""<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="{PENDULUM_LENGTH} 0 0" rpy="0 0 0"/>
      <mass value="{PENDULUM_MASS}"/>
      <inertia ixx="{PENDULUM_IC}" iyy="{PENDULUM_IC}" izz="{PENDULUM_IC}" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
</robot>
"""


@dataclass(frozen=True)
class Pendulum:
    robot: RobotModel
    m: float
    length: float
    inertia: float  # about the joint axis: I_c + m l^2
    g: float
    urdf: str

    @property
    def mgl(self) -> float:
        return self.m * self.g * self.length

    def torque(self, q, qdd) -> np.ndarray:
        """Closed-form inverse dynamics (see the comment on PENDULUM_URDF)."""
        return self.inertia * np.asarray(qdd) - self.mgl * np.cos(q)


@pytest.fixture(scope="session")
def pendulum() -> Pendulum:
    return Pendulum(
        robot=from_urdf(PENDULUM_URDF),
        m=PENDULUM_MASS,
        length=PENDULUM_LENGTH,
        inertia=PENDULUM_IC + PENDULUM_MASS * PENDULUM_LENGTH**2,
        g=GRAVITY,
        urdf=PENDULUM_URDF,
    )
