"""The simulated experiments of the paper's Section 4, and its published numbers.  No rclpy."""

from dataclasses import dataclass, field, replace
import math
from typing import Dict, List, Optional, Sequence

from uwmanip_control.core import hardware
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.core.trajectory import HoldProfile, SineProfile
from uwmanip_driver.mock.plant import Uncertainty
from uwmanip_driver.mock.waves import SwayParameters, WaveParameters

JOINT_NAMES = list(hardware.JOINT_NAMES)

# Table 4 and 5 of the paper, for the side-by-side comparison.
PAPER_TRACKING = {
    'SMC': [(0.27, 1.2120, 0.4939), (1.79, 1.6470, 1.8770)],
    'NRLSMC': [(0.27, 0.3187, 0.4941), (1.13, 1.6500, 1.8770)],
    'TDE-SMC': [(1.34, 0.0001, 0.0261), (1.09, 0.0002, 0.0077)],
    'TDE-NRLSMC': [(1.14, 0.0002, 0.0145), (1.09, 0.0001, 0.0045)],
}
PAPER_HOLDING_BAND_NM = (19.28, 22.36)
# Table 6: RMSE [rad] of joints 1 and 2 in the pool experiment (Section 5).
PAPER_EXPERIMENT = {'SMC': (0.6934, 0.8681), 'NRLSMC': (0.3824, 0.5215),
                    'TDE-SMC': (0.4061, 0.33), 'TDE-NRLSMC': (0.299, 0.3795)}
# Section 5's pool: level-two waves of 0.2 m at a peak frequency of 1.5 Hz.
EXPERIMENT_WAVE_FREQUENCY_HZ = 1.5
# The tethered vehicle's sway (an assumption: the paper gives no figure): 2 cm at the waves'
# frequency, in the arm's plane, 1.8 m/s^2 peak acceleration.
EXPERIMENT_SWAY = SwayParameters(amplitude=0.02, period=1.0 / EXPERIMENT_WAVE_FREQUENCY_HZ)
EXPERIMENT_BAUD = 9600  # the servo controllers' RS232 link
TABLE3_MBAR = (0.1, 0.1)  # [kg m^2] the paper's M_i; the controller's own default differs


@dataclass
class Scenario:
    """One simulated experiment."""

    name: str
    laws: Sequence[Law]
    reference: object
    q0: Sequence[float]
    duration: float
    waves: Optional[WaveParameters]
    uncertainty: Uncertainty
    gains: Dict[Law, Dict] = field(default_factory=dict)
    sway: Optional[SwayParameters] = None  # the vehicle's sway (base motion); None: fixed
    baud: Optional[int] = None  # the scenario's own link (uwmanip-sim compare uses it)


def setpoint_scenario() -> Scenario:
    """Section 4.2: q_d = (pi/2, pi/2) from rest, still water, epsilon = 5, k = 0."""
    sign_gains = {'epsilon': 5.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}
    return Scenario('setpoint', [Law.TDE_SMC, Law.TDE_NRLSMC],
                    HoldProfile((math.pi / 2, math.pi / 2)), (0.0, 0.0), 10.0, None,
                    Uncertainty(), {Law.TDE_SMC: sign_gains, Law.TDE_NRLSMC: nrl_gains})


def hold_scenario(q: Sequence[float], duration: float = 40.0) -> Scenario:
    """Hold the arm still at ``q`` [rad] (0 = hanging down) from 0.01 rad off, still water.

    A loop the discrete-time check calls unstable near ``q`` shows here as a limit cycle:
    torque that keeps swinging after settling although nothing moves the arm.  Laws, gains
    and plant are the Section 4.2 step's.
    """
    return replace(setpoint_scenario(), name='hold', reference=HoldProfile(tuple(q)),
                   q0=tuple(x + 0.01 for x in q), duration=duration)


def tracking_scenario() -> Scenario:
    """Section 4.3: Eq. 21 from q0 = (0.01, 0.01), waves and model uncertainty, 30 s."""
    sign_gains = {'epsilon': 5.0, 'k3': 3.0, 'mbar': TABLE3_MBAR}  # "k = 3": SMC, TDE-SMC
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}  # Table 3
    return Scenario('tracking', list(Law), SineProfile(), (0.01, 0.01), 30.0,
                    WaveParameters(), Uncertainty.paper(),
                    {Law.SMC: sign_gains, Law.TDE_SMC: sign_gains, Law.NRLSMC: nrl_gains,
                     Law.TDE_NRLSMC: nrl_gains})


def experiment_scenario() -> Scenario:
    """Section 5: the pool experiment, as far as the paper describes it.

    Eq. 21 from q0 = (0.01, 0.01) with the Table 3 gains (k = 3 for the sign laws), over the
    9600 bps link (its sample period and latency, TDE on the torque the servos report),
    level-two waves of hs = 0.2 m peaking at 1.5 Hz (tp = 0.667 s), the paper's model error,
    and the tethered vehicle's sway (``EXPERIMENT_SWAY``).  At 1.5 Hz the deep-water wave
    number is k = w^2 / g = 9.1 1/m, so at the arm's base 1 m down the flow is
    exp(-9.1) = 1e-4 of the surface's: the waves reach the arm through the vehicle's sway,
    not through the water.  (The Section 4.3 scenario uses tp = 3 s, k = 0.45 1/m, so that
    its waves act on the arm at that depth, as its Figure 5 needs.)
    """
    base = tracking_scenario()
    waves = replace(base.waves, tp=1.0 / EXPERIMENT_WAVE_FREQUENCY_HZ)
    return Scenario('experiment', list(Law), base.reference, base.q0, base.duration, waves,
                    base.uncertainty, base.gains, sway=EXPERIMENT_SWAY, baud=EXPERIMENT_BAUD)


SCENARIOS = {'setpoint': setpoint_scenario, 'tracking': tracking_scenario,
             'experiment': experiment_scenario}


def rmse_floor(scenario: Scenario, c: float = 5.0) -> List[float]:
    """|e(0)| / sqrt(2 c T): no law with s(0) > 0 can do better while s reaches zero."""
    p, _, _ = scenario.reference.sample(0.0)
    return [abs(p[i] - scenario.q0[i]) / math.sqrt(2.0 * c * scenario.duration)
            for i in range(2)]
