"""Slots of the packed contact parameter vector (float64), shared by every kernel.

Kernels take arrays and scalars only, so a contact model travels into numba as one float64 vector.
"""
LAW = 0          # 0 linear springs, 1 Hertz-Mindlin
K1 = 1           # linear direct: kn [N/m]; linear deformability: E_mod [Pa]; Hertz: E [Pa]
K2 = 2           # linear direct: ks [N/m]; linear deformability: k_ratio [-]; Hertz: Poisson ratio [-]
STIFF_MODE = 3   # linear: 0 direct (kn, ks), 1 PFC deformability (E_mod, k_ratio)
MU = 4           # sliding (Coulomb) friction coefficient [-]
ETA_N = 5        # mass-proportional normal damping [1/s]: c_n += eta_n * m_eff
ETA_T = 6        # mass-proportional tangential damping [1/s]
BETA_N = 7       # normal critical-damping ratio [-]: c_n += 2 beta_n sqrt(m_eff kn)
BETA_T = 8       # tangential critical-damping ratio [-]
ROLLING = 9      # 1 rolling resistance on, 0 off
KR_FACTOR = 10   # rolling stiffness k_r = KR_FACTOR * k_s * Rbar^2 [-]
GAMMA_R = 11     # rolling viscous damping [N s/m]: moment -= GAMMA_R * Rbar^2 * omega_roll
SIZE = 12

LAW_LINEAR = 0
LAW_HERTZ = 1
