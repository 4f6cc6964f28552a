"""Users' own moves x oils (docs/controller.md section 9): the SMC at its defaults on the monolithic
loop, each move with its share of what the valve can follow (controller_fmu/move_limits.py).

    python -m bench.move_limits_table          # the table of docs/controller.md section 9

A sine is measured from 0.5 s to 3 s; a point-to-point move starts at 1 s (after the start-up move
from the paper's initial state) and is measured from its start to 1 s after its end. Plant: the
nominal arm (M 22 kg) with the oil's beta_e and air_fraction; the controller keeps its defaults
(its estimate starts at 15e9).
"""
import math
import sys
from multiprocessing import Pool

import numpy as np

from controller_fmu import move_limits
from bench.monolithic import simulate_monolithic
from plant_fmu import arm_model

DEG = math.pi / 180.0
I_MAX = 200.0  # mA, the controllers' default saturation
OILS = tuple({"beta_e": beta, "air_fraction": air} for beta in (1e9, 3e9, 1e10, 3e10) for air in (0.0, 0.005, 0.01))
MOVE_START = 1.0  # s


def sine(frequency, amplitude_deg):
    return (f"sine {amplitude_deg:g} deg at {frequency:g} Hz", {"shape": "sine", "frequency": frequency, "amplitude": amplitude_deg * DEG},
            move_limits.sine_peaks(amplitude_deg * DEG, frequency), (0.5, 3.0))


def point_to_point(order, distance_deg, duration):
    trajectory = {"shape": order, "theta_start": 15.0 * DEG, "theta_end": (15.0 + distance_deg) * DEG,
                  "t_start": MOVE_START, "duration": duration}
    return (f"{order} {distance_deg:g} deg in {duration:g} s", trajectory,
            move_limits.point_to_point_peaks(distance_deg * DEG, duration, order), (MOVE_START, MOVE_START + duration + 1.0))


MOVES = (sine(0.5, 7.5), sine(1.0, 7.5), sine(1.5, 7.5), sine(2.0, 5.0), sine(2.0, 7.5),
         point_to_point("quintic", 15.0, 1.0), point_to_point("quintic", 15.0, 0.4), point_to_point("septic", 20.0, 0.5),
         point_to_point("septic", 15.0, 0.3))


def move_error(plant: dict, trajectory: dict, window: tuple) -> tuple:
    """(max |error| deg over the window (s), lowest chamber pressure bar) of the SMC at its defaults."""
    r = simulate_monolithic(window[1], 0.005, plant=plant, trajectory=trajectory)
    keep = (r["time"] >= window[0]) & (r["time"] <= window[1])
    e = np.abs(r["theta"] - r["theta_ref"])[keep]
    return float(np.max(e) / DEG), float(min(r["p1"].min(), r["p2"].min()) / 1e5)


def _job(args):
    return move_error(*args)


def usage(peaks) -> float:
    return move_limits.move_usage(*peaks, arm_model.default_parameters(), I_MAX)


def table(processes: int = 2) -> dict:
    jobs = [(oil, trajectory, window) for _, trajectory, _, window in MOVES for oil in OILS]
    with Pool(processes) as pool:
        results = pool.map(_job, jobs)
    return {(name, k): results[i * len(OILS) + k] for i, (name, *_) in enumerate(MOVES) for k in range(len(OILS))}


def main(argv=None):
    omega_max, alpha_max = move_limits.following_limits(arm_model.default_parameters(), I_MAX)
    print(f"limits (nominal arm, {I_MAX:g} mA): {omega_max:.2f} rad/s, {alpha_max:.1f} rad/s2; "
          "max |error| (deg), lowest chamber pressure (bar) in parentheses")
    rows = table()
    print("| move | peak rad/s, rad/s2 | share of the limit | " + " | ".join(
        "%.0e%s" % (oil["beta_e"], f", air {100 * oil['air_fraction']:g} %" if oil["air_fraction"] else "") for oil in OILS) + " |")
    print("|---|---|---|" + "---|" * len(OILS))
    for name, _, peaks, _ in MOVES:
        share = usage(peaks)
        mark = "" if share <= 0.7 else " (beyond 70 %)"
        cells = []
        for k in range(len(OILS)):
            err, p_min = rows[name, k]
            cell = "%.4f" % err
            cells.append(("**%s**" % cell if err > 0.02 and share <= 0.7 else cell) + (" (%.0f)" % p_min if p_min < 5.0 else ""))
        print("| %s | %.2f, %.1f | %.2f%s | %s |" % (name, peaks[0], peaks[1], share, mark, " | ".join(cells)))


if __name__ == "__main__":
    sys.exit(main())
