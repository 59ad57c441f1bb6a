#!/usr/bin/env python3
"""A velocity step on the embedded simulated joint, scored as `gateway step` scores it.

    pip install ./gateway/python
    python3 examples/python/step.py [--bus sim] [--velocity 0.1] [--compensation observer]

On a real joint (`--bus can0`) the step turns the link by about velocity × 3 s: make sure it is
free to move.
"""

import argparse

import canjoint


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bus", default="sim")
    parser.add_argument("--velocity", type=float, default=0.1)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--compensation", default="observer")
    args = parser.parse_args()

    with canjoint.Gateway(bus=args.bus, compensation=args.compensation) as gw:
        metrics = gw.step(args.velocity, duration_s=args.duration).wait()
        print(f"step {args.velocity} rad/s on {gw.bus} ({gw.protocol}), compensation {args.compensation}")
        print(f"  rise time 10-90 %: {metrics['rise_time_s'] * 1e3:.1f} ms   overshoot {metrics['overshoot_pct']:.1f} %")
        print(f"  RMS velocity error {metrics['rms_vel_error_rad_s']:.5f} rad/s")
        if metrics["observer_friction"]:
            print(f"  friction estimate vs plant truth: RMSE {metrics['observer_friction']['rmse_nm']:.3f} N·m")


if __name__ == "__main__":
    main()
