#!/usr/bin/env python3
"""A position sinusoid: the friction estimate against the simulated plant's truth, plotted.

    python3 examples/python/sine_plot.py [--out sine.png]

Subscribes to every cycle while the sine runs and plots with matplotlib when it is installed
(`pip install matplotlib`); without it, prints the metrics only.
"""

import argparse

import numpy as np

import canjoint


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--amplitude", type=float, default=0.5)
    parser.add_argument("--frequency", type=float, default=0.5)
    parser.add_argument("--duration", type=float, default=6.0)
    parser.add_argument("--out", default="sine.png")
    args = parser.parse_args()

    with canjoint.Gateway() as gw:
        states = []
        sub = gw.subscribe(queue=100_000, callback=states.append)
        motion = gw.sine(args.amplitude, args.frequency, duration_s=args.duration)
        metrics = motion.wait()
        sub.close()
    own = [s for s in states if s.motion_id[0] == motion.id]
    t = np.array([s.t_s for s in own]) - own[0].t_s
    estimate = np.array([s.friction_est_nm[0] for s in own])
    truth = np.array([s.friction_true_nm[0] for s in own])
    print(f"RMS position error after 1 s: {metrics['rms_pos_error_rad']:.6f} rad")
    print(f"friction estimate RMSE: {metrics['observer_friction']['rmse_nm']:.3f} N·m")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    fig, ax = plt.subplots()
    ax.plot(t, truth, label="plant's friction")
    ax.plot(t, estimate, label="observer's estimate")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("friction (N·m)")
    ax.legend()
    fig.savefig(args.out)
    print(f"plot: {args.out}")


if __name__ == "__main__":
    main()
