"""The simulated experiments of the paper's Section 4, and its published numbers.  No rclpy."""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence

from uwmanip_control.core import hardware
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.core.trajectory import HoldProfile, SineProfile
from uwmanip_driver.mock.plant import Uncertainty
from uwmanip_driver.mock.waves import WaveParameters

JOINT_NAMES = list(hardware.JOINT_NAMES)

# Table 4 and 5 of the paper, for the side-by-side comparison.
PAPER_TRACKING = {
    'SMC': [(0.27, 1.2120, 0.4939), (1.79, 1.6470, 1.8770)],
    'NRLSMC': [(0.27, 0.3187, 0.4941), (1.13, 1.6500, 1.8770)],
    'TDE-SMC': [(1.34, 0.0001, 0.0261), (1.09, 0.0002, 0.0077)],
    'TDE-NRLSMC': [(1.14, 0.0002, 0.0145), (1.09, 0.0001, 0.0045)],
}
PAPER_HOLDING_BAND_NM = (19.28, 22.36)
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


def setpoint_scenario() -> Scenario:
    """Section 4.2: q_d = (pi/2, pi/2) from rest, still water, epsilon = 5, k = 0."""
    sign_gains = {'epsilon': 5.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}
    return Scenario('setpoint', [Law.TDE_SMC, Law.TDE_NRLSMC],
                    HoldProfile((math.pi / 2, math.pi / 2)), (0.0, 0.0), 10.0, None,
                    Uncertainty(), {Law.TDE_SMC: sign_gains, Law.TDE_NRLSMC: nrl_gains})


def tracking_scenario() -> Scenario:
    """Section 4.3: Eq. 21 from q0 = (0.01, 0.01), waves and model uncertainty, 30 s."""
    sign_gains = {'epsilon': 5.0, 'k3': 3.0, 'mbar': TABLE3_MBAR}  # "k = 3": SMC, TDE-SMC
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0, 'mbar': TABLE3_MBAR}  # Table 3
    return Scenario('tracking', list(Law), SineProfile(), (0.01, 0.01), 30.0,
                    WaveParameters(), Uncertainty.paper(),
                    {Law.SMC: sign_gains, Law.TDE_SMC: sign_gains, Law.NRLSMC: nrl_gains,
                     Law.TDE_NRLSMC: nrl_gains})


SCENARIOS = {'setpoint': setpoint_scenario, 'tracking': tracking_scenario}


def rmse_floor(scenario: Scenario, c: float = 5.0) -> List[float]:
    """|e(0)| / sqrt(2 c T): no law with s(0) > 0 can do better while s reaches zero."""
    p, _, _ = scenario.reference.sample(0.0)
    return [abs(p[i] - scenario.q0[i]) / math.sqrt(2.0 * c * scenario.duration)
            for i in range(2)]
