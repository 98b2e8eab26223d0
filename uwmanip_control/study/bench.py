"""Benchmarks: ``uwmanip-bench [--json] [--suite core|ros|link|all]``.

core: one control step of each law (2 joints, TDE and saturation); the simulation
      speed-up (simulated seconds per wall second for the plant and TDE-NRLSMC at 1 ms) of
      the fast engine and of the reference loop beside it, and the batch engine's
      aggregate speed-up at 1024 runs.
ros:  controller latency, lockstep throughput and 1 kHz real-time misses across processes,
      each beside a bare rclpy ping-pong measured in the same run (``ros_bench.py``).
link: serial link rate, driver latency and CPU against the 9600 bps wire (``link_bench.py``).

Timings are reported with a reference measured in the same run (the 1 kHz budget, the
ping-pong floor or the wire limit), because the machines are shared and noisy.
"""

import argparse
import json
import statistics
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

from uwmanip_control.core.metrics import percentile
from uwmanip_control.core.sliding_mode import ControllerConfig, Law, SlidingModeController
from uwmanip_control.core.trajectory import SineProfile
from uwmanip_control.study import engine
from uwmanip_control.study.batch import run_batch, RunSpec
from uwmanip_control.study.sim import simulate, tracking_scenario


def control_step_us(law: Law, steps: int = 20000) -> Dict[str, float]:
    """Median and p99 [us] of one controller step, on a moving reference."""
    ctrl = SlidingModeController(ControllerConfig.create(2, law=law))
    ref = SineProfile()
    samples: List[float] = []
    clock = time.perf_counter_ns
    q = [0.0, 0.0]
    qd = [0.0, 0.0]
    for k in range(steps):
        t = k * 0.001
        p, v, a = ref.sample(t)
        t0 = clock()
        out = ctrl.step(t, q, qd, p, v, a)
        samples.append((clock() - t0) / 1000.0)
        # A crude plant keeps the signals realistic without timing it.
        for i in range(2):
            qd[i] += 0.001 * (out.tau[i] - 2.0 * qd[i]) / 0.5
            q[i] += 0.001 * qd[i]
    warm = samples[steps // 10:]
    return {'median': statistics.median(warm), 'p99': percentile(warm, 99.0)}


def sim_speedup(duration: float = 30.0, runner: Callable = engine.run) -> float:
    """Measure simulated seconds per wall second of one run: plant + waves + TDE-NRLSMC at 1 ms.

    The Section 4.3 scenario, its whole 30 s, everything a run builds (wave table,
    reference) included; numba's compilation is not (``engine.warm_up`` first).
    """
    scenario = tracking_scenario()
    t0 = time.perf_counter()
    runner(scenario, Law.TDE_NRLSMC, duration=duration)
    return duration / (time.perf_counter() - t0)


def batch_speedup(size: int = 1024, duration: float = 10.0) -> Dict:
    """Measure the aggregate simulated seconds per wall second of a batch of ``size`` runs.

    Laws x gain sets x wave seeds on the Section 4.3 scenario: the four laws, size / 16
    gain sets each (c and k1 varied), four seeds.
    """
    scenario = tracking_scenario()
    specs = []
    for i in range(size):
        law = list(Law)[i % 4]
        gains = dict(scenario.gains.get(law, {}))
        scale = 1.0 + 0.01 * ((i // 16) % 64)
        cfg = ControllerConfig.create(2, law=law, **gains).updated(
            c=(5.0 * scale, 5.0 * scale))
        specs.append(RunSpec(law=law, config=cfg, seed=1 + (i // 4) % 4))
    t0 = time.perf_counter()
    run_batch(scenario, specs, duration=duration)
    wall = time.perf_counter() - t0
    return {'speedup': size * duration / wall, 'size': size, 'duration_s': duration,
            'wall_s': wall}


def core_suite() -> Dict:
    steps = {law.value: control_step_us(law) for law in Law}
    engine.warm_up()
    run_batch(tracking_scenario(), [RunSpec()], duration=0.01)  # compile the batch too
    # The reference loop (the real controller classes) in the same run, for the ratio.
    reference = sim_speedup(5.0, simulate)
    fast = sim_speedup()
    batch = batch_speedup()
    out = {'control_step_us': steps, 'sim_speedup': fast,
           'sim_speedup_reference_loop': reference, 'sim_engine_ratio': fast / reference,
           'batch_speedup': batch['speedup'], 'batch_size': batch['size'],
           'batch': batch, 'jit': engine.JIT}
    out['control_step_budget_share_1khz'] = max(v['median'] for v in steps.values()) / 1000.0
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog='uwmanip-bench', description=__doc__.split('\n')[0])
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--suite', choices=['core', 'ros', 'link', 'all'], default='core')
    args = p.parse_args(argv)
    result: Dict = {}
    if args.suite in ('core', 'all'):
        result.update(core_suite())
    if args.suite in ('ros', 'all'):
        from uwmanip_control.study import ros_bench
        result['ros'] = ros_bench.run()
    if args.suite in ('link', 'all'):
        from uwmanip_control.study import link_bench
        result['link'] = link_bench.run()
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
