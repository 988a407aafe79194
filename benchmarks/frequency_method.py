"""The fast method against the modal stage: accuracy and SD calibration, 20 windows per row.

    python benchmarks/frequency_method.py [--seeds 20]

Paper plant (Table 1), linear, 1.8 s windows at 1 kHz, two sensor sets (full states;
encoder + gyro + 3 strain gauges), two excitations (the paper's 50 sin(3.5 t) from rest; a
PRBS +-20 N m with 10 ms bits), noise 1 % and 5 % of each channel's RMS (seeds 100, 101, ...).
Prints the Markdown table of docs/accuracy.md ("The fast method"): per method the OK count,
the median |error| of m_e and J_e in % over the OK estimates, and the RMS of (estimate - truth)
/ reported SD over both (1 = the SDs are honest).
"""
from __future__ import annotations

import argparse

import numpy as np

from payload_id.identification import IdentifierConfig, Window, identify
from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors, strain_gauge_sensors
from payload_id.simulation import PaperBurst, Prbs, add_noise, simulate

METHODS = ("modal", "frequency")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    truth = (PAPER_PLANT.payload_mass, PAPER_PLANT.payload_inertia)
    print("| sensors | excitation | noise | " + " | ".join(
        f"{m} OK | m_e % | J_e % | z RMS" for m in METHODS) + " |")
    print("|---|---|---|" + "---|---|---|---|" * len(METHODS))
    for sl, sensors in (("full states", full_state_sensors(2)),
                        ("encoder+gyro+3 strain", strain_gauge_sensors())):
        for xl, exc in (("paper sine", PaperBurst()),
                        ("PRBS", Prbs(amplitude=20.0, bit_time=0.01, seed=0))):
            rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, exc, 1.8, 1e-3)
            for noise in (0.01, 0.05):
                cells = []
                for m in METHODS:
                    cfg = IdentifierConfig(PAPER_PLANT, sensors, method=m)
                    em, ej, z = [], [], []
                    for seed in range(args.seeds):
                        y, _ = add_noise(rec.y, noise, 100 + seed)
                        est = identify(Window(rec.t, rec.tau, y, sensors.names), cfg)
                        if est.status != "OK":
                            continue
                        em.append(abs(est.mass / truth[0] - 1) * 100)
                        ej.append(abs(est.inertia / truth[1] - 1) * 100)
                        z += [(est.mass - truth[0]) / est.sd_mass,
                              (est.inertia - truth[1]) / est.sd_inertia]
                    med = (lambda v: f"{np.median(v):.3g}" if v else "-")
                    zr = f"{np.sqrt(np.mean(np.square(z))):.2f}" if z else "-"
                    cells.append(f"{len(em)}/{args.seeds} | {med(em)} | {med(ej)} | {zr}")
                print(f"| {sl} | {xl} | {noise:g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
