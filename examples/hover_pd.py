import numpy as np

from fwa_mj.control.base import Command
from fwa_mj.rotations import euler_to_rotmat


class HoverPd:  # PD on position to a body force, PD on attitude to stay level
    def __init__(self, params, ctx):
        self.c, self.wn = ctx, float(params.get("wn", 3.0))
    def reset(self, measurement):
        pass
    def update(self, t, m, ref):
        U = ref.a_W + self.wn**2 * (ref.p_W - m.p_W) + 2 * self.wn * (ref.v_W - m.v_W)
        F_B = euler_to_rotmat(*m.euler).T @ (self.c.mass_kg * (U + [0, 0, self.c.gravity_mps2]))
        M_B = np.multiply(self.c.inertia_kgm2, -400 * m.euler * [1, 1, 0] - 40 * m.omega_B)
        return Command(F_B=F_B, M_B=M_B, telemetry={"accel_demand_mps2": np.linalg.norm(U)})
