"""ISI platform: the coupled x–theta pair of the paper's Appendix B.

The paper's 6-DoF model ``M u'' + K u = 0`` decouples into (x, theta_y),
(y, theta_x), z and psi.  The x–theta pair uses

    M = diag(m_u, J_yy),   K = [[3 k_xx, 3 k_xx h], [3 k_xx h, k_theta]],
    k_theta = 1.5 k_zz r_s**2 + 3 k_xx h**2 - m_u g h - m_s g h_s,

with h = z_CoG - z_LZMP and h_s = z_s - z_CoG.  We add a small modal damping
``damping_ratio`` on both modes (a real ISI's flexures have a Q of order 100);
the damping acts on the platform-to-ground relative motion, as passive
damping does:

    M u'' + C (u' - u_g') + K (u - u_g) = f,   f = [F_x, tau_y].

``u_g`` is the ground's rigid-body motion referred to the platform's centre
of gravity; ``f`` is the actuators' force along x and torque about y at the
centre of gravity.  All quantities are SI (m, rad, N, N m).

Examples
--------
>>> isi = IsiModel(IsiParams(m_u=415.35, m_s=209.65, J_yy=72.4, r_s=0.3,
...                          z_cog=0.6949, z_lzmp=0.6128, z_s=0.9, k_xx=1.37e4,
...                          k_zz=3.34e4, g=9.81, damping_ratio=0.005))
>>> round(isi.k_theta, 1)
4029.7
>>> [round(f, 3) for f in isi.modes_hz()]
[1.105, 1.642]
"""
from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from offline_opt.config import Sources, require_positive
from offline_opt.statespace import StateSpace


@dataclasses.dataclass(frozen=True, kw_only=True)
class IsiParams:
    """Parameters of the paper's Table in Appendix B (SI units)."""

    m_u: float  #: moving mass of the platform, kg
    m_s: float  #: moving mass of the payload, kg
    J_yy: float  #: moment of inertia about y, kg m^2
    r_s: float  #: radius of the blade-spring tips, m
    z_cog: float  #: platform centre of gravity above ground, m
    z_lzmp: float  #: flexure's lowest-zero-moment point above ground, m
    z_s: float  #: payload centre of gravity above ground, m
    k_xx: float  #: flexure stiffness along x, N/m
    k_zz: float  #: blade-spring stiffness along z, N/m
    g: float  #: gravitational acceleration, m/s^2
    damping_ratio: float  #: modal damping added to both modes (not in the paper)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "m_u", "m_s", "J_yy", "r_s", "k_xx", "k_zz", "g", "damping_ratio")
        h, h_s = self.z_cog - self.z_lzmp, self.z_s - self.z_cog
        k_theta = 1.5 * self.k_zz * self.r_s**2 + 3 * self.k_xx * h**2 - self.m_u * self.g * h - self.m_s * self.g * h_s
        if k_theta <= 0:
            from offline_opt.config import ConfigError
            raise ConfigError(f"{where}: {prefix}.k_zz: tilt stiffness k_theta = {k_theta:.4g} N m/rad is not "
                              "positive (gravity beats the springs): the platform would topple")
        if not self.damping_ratio < 1:
            from offline_opt.config import ConfigError
            raise ConfigError(f"{where}: {prefix}.damping_ratio: must be < 1 (a small damping), got {self.damping_ratio}")


class IsiModel:
    """Linear x–theta dynamics of the ISI platform."""

    def __init__(self, params: IsiParams):
        self.params = p = params
        self.h = p.z_cog - p.z_lzmp
        self.h_s = p.z_s - p.z_cog
        self.k_theta = 1.5 * p.k_zz * p.r_s**2 + 3 * p.k_xx * self.h**2 - p.m_u * p.g * self.h - p.m_s * p.g * self.h_s
        if self.k_theta <= 0:
            raise ValueError(f"ISI tilt stiffness k_theta = {self.k_theta:.4g} N m/rad is not positive: the platform is unstable")
        self.M = np.diag([p.m_u, p.J_yy])
        kx = 3 * p.k_xx
        self.K = np.array([[kx, kx * self.h], [kx * self.h, self.k_theta]])
        # Modal damping: C = M Phi diag(2 zeta w) Phi^T M, Phi mass-normalised.
        w2, phi = scipy.linalg.eigh(self.K, self.M)
        if np.any(w2 <= 0):
            raise ValueError("ISI stiffness matrix is not positive definite")
        self._w = np.sqrt(w2)
        self.C = self.M @ phi @ np.diag(2 * p.damping_ratio * self._w) @ phi.T @ self.M

    def modes_hz(self) -> list[float]:
        """Undamped coupled x–theta mode frequencies in Hz, ascending."""
        return sorted(float(w / (2 * np.pi)) for w in self._w)

    def _ss(self, input_matrix: np.ndarray, feedthrough_c: np.ndarray) -> StateSpace:
        # State [q, q' - M^-1 C_in u]; this keeps the ground path proper
        # although the ground enters through C u_g'.
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ self.K, -Minv @ self.C]])
        Bc = Minv @ feedthrough_c
        B = np.vstack([Bc, Minv @ input_matrix - Minv @ self.C @ Bc])
        C = np.hstack([np.eye(2), np.zeros((2, 2))])
        return StateSpace(A, B, C, np.zeros((2, input_matrix.shape[1])))

    def ground_to_platform(self) -> StateSpace:
        """Transfer matrix [x_g, theta_g] -> [x, theta] (m -> m, rad -> rad)."""
        return self._ss(self.K, self.C)

    def actuator_to_platform(self) -> StateSpace:
        """Transfer matrix [F_x, tau_y] -> [x, theta] (N -> m, N m -> rad)."""
        return self._ss(np.eye(2), np.zeros((2, 2)))

    def decoupling_matrix(self) -> np.ndarray:
        """[F_x, tau_y] = M [x command (N), theta command (N m)]: the ISI's static Cartesian basis.

        The x command's torque h F makes K^-1 [F, tau] level (theta = 0 at DC), the theta command's force
        3 k_xx h tau / k_theta keeps it in place (x = 0 at DC); above the modes the mass matrix, diagonal
        at the centre of gravity, couples them again.
        """
        kx = self.K[0, 0]
        return np.array([[1.0, kx * self.h / self.k_theta], [self.h, 1.0]])
