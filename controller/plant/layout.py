"""Index layout of the flat float64 arrays the numba kernels work on.

The twin's state, parameters, per-call inputs and faults are each one contiguous ``float64``
array (one numba call per control period, few arguments to unbox). The names below are
module-level ``int`` constants, frozen into the kernels at compile time. A name marks the first
element of a group; e.g. ``S_Q + i`` is joint i's angle.

Orders (docs/conventions.md): joints 0 shoulder, 1 elbow; couples 0 sh-flex, 1 sh-ext,
2 el-flex, 3 el-ext; valves 2c supply and 2c+1 exhaust of couple c; reflex groups 0 shoulder
flexors, 1 shoulder extensors, 2 elbow flexors, 3 elbow extensors.
"""

from __future__ import annotations


class _Alloc:
    def __init__(self) -> None:
        self.n = 0

    def __call__(self, k: int = 1) -> int:
        i = self.n
        self.n += k
        return i


# ---------------------------------------------------------------- state S
_s = _Alloc()
S_T = _s()  # simulated time, s
S_Q = _s(2)  # joint angles, rad (theta1 absolute, theta2 relative)
S_QD = _s(2)  # joint rates, rad/s
S_P = _s(4)  # couple pressures, ABSOLUTE Pa
S_Z = _s(4)  # Dahl hysteresis state per couple, in [-1, 1]
S_PS = _s()  # supply pressure at the valves, absolute Pa
S_SP = _s(8)  # spool position per valve, 0 closed .. 1 open
S_SAVG = _s(8)  # mean effective opening over the last substep (after faults)
S_DRV = _s(8)  # armature drive 0/1 (spool moving towards it)
S_COIL = _s(8)  # coil signal 0/1 from the PWM
S_TDRV = _s(8)  # time of the pending drive change, s (inf: none)
S_TFALL = _s(8)  # time of the next falling PWM edge, s (inf: none)
S_TPER = _s(8)  # start of the next PWM period, s
S_DUTY = _s(8)  # duty latched for the current PWM period
S_ACT = _s(4)  # reflex activation per group, N m
S_MIN = _s(4)  # cumulative air mass into each couple, kg
S_MOUT = _s(4)  # cumulative air mass out of each couple, kg
S_MSUP = _s()  # cumulative air mass drawn from the supply, kg
S_TAUH = _s(2)  # human torque on the joints in the last substep, N m
S_TAUA = _s(2)  # actuator (belt) torque in the last substep, N m
S_FC = _s(4)  # couple force on the belt in the last substep, N
S_WACT = _s()  # cumulative work of the actuators on the joints, J
S_WHUM = _s()  # cumulative work of the human torque on the joints, J
S_WDIS = _s()  # cumulative work dissipated by joint friction + stop damping, J
S_BIDX = _s()  # ring-buffer index of the newest history column
S_NIDX = _s()  # next unused entry of the noise block
S_STEPS = _s()  # substeps taken
S_SIZE = _s.n

# ---------------------------------------------------------------- parameters P
_p = _Alloc()
P_H = _p()  # nominal substep, s
P_L1 = _p()
P_L2 = _p()
P_MA = _p()  # link a (robot link 1 + upper arm + elbow joint mass): mass, kg
P_LCA = _p()  # CoM distance from the shoulder, m
P_IA = _p()  # inertia about own CoM, kg m^2
P_MB = _p()  # link b (robot link 2 + handle + forearm and hand)
P_LCB = _p()  # CoM distance from the elbow, m
P_IB = _p()
P_G = _p()  # gravity, m/s^2
P_BJ = _p(2)  # joint viscous friction, N m s/rad
P_TC = _p(2)  # joint Coulomb friction, N m
P_WS = _p()  # Coulomb smoothing rate, rad/s
P_QLO = _p(2)  # lower stop position, rad
P_QHI = _p(2)  # upper stop position, rad
P_KSTOP = _p()  # stop stiffness, N m/rad
P_CSTOP = _p()  # stop damping, N m s/rad
P_R = _p()  # pulley radius, m
P_NMC = _p()  # muscles per couple
# per couple
P_X0 = _p(4)  # contraction offset: x = X0 + XSIGN * r * q_joint, m
P_XSIGN = _p(4)  # +1 flexion couple, -1 extension couple
P_ETA = _p(4)
P_PTH = _p(4)  # bladder threshold pressure, Pa
P_PMAX = _p(4)  # bladder pressure reached at x_max, Pa
P_PEXP = _p(4)  # bladder exponent m
P_XMAX = _p(4)  # max contraction, m
P_MUH = _p(4)  # hysteresis fraction
P_DELTA = _p(4)  # Dahl presliding displacement, m
P_CV = _p(4)  # muscle viscous, N s/m (per muscle)
P_KF = _p(4)  # fibre stiffness for x < 0, N/m (per muscle)
P_VDEAD = _p(4)  # dead volume per couple, m^3
P_XMIN = _p(4)  # clamp for the lobe geometry, m
P_TX0 = _p(4)  # geometry table: first node, m
P_TDX = _p(4)  # node spacing, m
P_TN = _p(4)  # node count
# per valve
P_VC = _p(8)  # sonic conductance, m^3/(s Pa)
P_VB = _p(8)  # critical pressure ratio
P_TON = _p(8)  # on dead time, s
P_TOFF = _p(8)  # off dead time, s
P_TSTR = _p(8)  # stroke time, s
P_VPH = _p(8)  # PWM phase offset, s
P_BLAM = _p()  # laminar ratio
P_VM = _p()  # subsonic exponent
P_TPWM = _p()  # PWM period, s
P_LATCH = _p()  # 1: duty latched per PWM period, 0: streamed (a new duty acts at once)
# gas and supply
P_RGAS = _p()
P_TS = _p()  # gas / supply temperature, K
P_PATM = _p()  # Pa absolute
P_RHO0 = _p()
P_T0 = _p()
P_AIN = _p()
P_AOUT = _p()
P_AVOL = _p()
P_PREG = _p()  # regulated supply, absolute Pa
P_DROOP = _p()  # Pa per kg/s of supply flow
P_TAUS = _p()  # supply time constant, s
P_TAUL = _p()  # supply-loss decay time constant, s
# human
P_HON = _p()  # 1: human model on
P_K0 = _p(2)  # passive stiffness, N m/rad
P_QREST = _p(2)
P_BH = _p(2)  # passive damping, N m s/rad
P_TE = _p(2)  # end-range torque at the anatomical limit, N m
P_QALO = _p(2)  # anatomical limits, rad
P_QAHI = _p(2)
P_WEND = _p(2)  # end-range e-folding angle, rad
P_RON = _p(4)  # reflex group on
P_GV = _p(4)  # N m per rad/s above threshold
P_VTH = _p(4)  # velocity threshold, rad/s
P_GP = _p(4)  # N m per rad past the dynamic threshold
P_LAM0 = _p(4)  # static stretch threshold, rad of stretch
P_MU = _p(4)  # threshold drop per unit stretch velocity, s
P_TMAX = _p(4)  # torque cap, N m
P_TAUA = _p()  # activation time constant, s
P_NRD = _p()  # reflex delay in substeps
P_VON = _p()  # 1: voluntary intent active
P_KH = _p(2)
P_DH = _p(2)
P_TVMAX = _p(2)
P_TRA = _p(2)  # tremor amplitude, N m
P_TRF = _p(2)  # tremor frequency, Hz
P_TRPH = _p(2)  # tremor phase, rad
# sensors
P_ARC = _p()  # electrical arc, rad
P_VREF = _p()  # pot supply, V
P_QMID = _p(2)  # joint angle at mid-track, rad
P_MOUNT = _p(2)  # mounting offset, rad
P_LINA = _p(8)  # linearity harmonics: 4 sine amplitudes per joint (fraction of FS)
P_LINP = _p(8)  # 4 phases per joint
P_LINC = _p(4)  # best-fit line removed: intercept, slope per joint
P_LOAD = _p()  # R_pot / R_input
P_ADCLO = _p()  # ADC range low, V
P_LSB = _p()  # V per code
P_NCODE = _p()  # codes
P_NOISE = _p()  # pot noise, V RMS
P_DELAY = _p()  # transport delay, s
P_PFS = _p()  # pressure transducer full scale, Pa
P_POFF = _p(5)  # pressure offsets (4 couples + supply), Pa
P_PNOISE = _p()  # Pa RMS
P_SIZE = _p.n

# ---------------------------------------------------------------- inputs U (per write)
_u = _Alloc()
U_INT0 = _u(2)  # intent angle at the start of the period
U_INT1 = _u(2)  # intent angle at its end
U_EFFORT = _u()  # voluntary effort 0..1
U_FEXT = _u(2)  # external force on the handle (x, y), N
U_SIZE = _u.n

# ---------------------------------------------------------------- faults F
_f = _Alloc()
F_VMODE = _f(8)  # 0 healthy, 1 stuck open, 2 stuck closed
F_VT = _f(8)  # start time of the valve fault
F_SUPT = _f()  # supply loss start (inf: none)
F_DROPT = _f(2)  # potentiometer dropout start
F_JUMPT = _f(2)  # potentiometer jump start
F_JUMP = _f(2)  # jump size, rad of shaft angle
F_SIZE = _f.n

# ---------------------------------------------------------------- history ring buffer rows
B_T = 0
B_Q = 1  # 2 rows
B_ACMD = 3  # 4 rows: reflex commands (delayed by P_NRD)
B_ROWS = 7

# ---------------------------------------------------------------- sensor output O
O_VOLTS = 0  # 2
O_Q = 2  # 2
O_P = 4  # 4 gauge Pa
O_PS = 8  # supply gauge Pa
O_SIZE = 9

# kernel status codes
OK = 0
BAD_DUTY = 1
DIVERGED = 2
