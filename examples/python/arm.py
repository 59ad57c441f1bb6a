#!/usr/bin/env python3
"""The 2-DOF planar arm from its file: a joint-space sine on both joints, then each joint's
metrics and the final state as numpy arrays.

    python3 examples/python/arm.py [--arm gateway/arms/planar2.toml]
"""

import argparse
import pathlib

import canjoint

ARMS = pathlib.Path(__file__).resolve().parents[2] / "gateway" / "arms"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default=str(ARMS / "planar2.toml"))
    args = parser.parse_args()

    with canjoint.Gateway(arm=args.arm) as gw:
        motion = gw.sine(0.1, 0.5, duration_s=4.0)
        motion.wait()
        for joint in motion.joints:
            m = joint["metrics"]
            print(f"node {joint['node']}: RMS position error {m['rms_pos_error_rad']:.6f} rad")
        print("q =", gw.state.q_rad, "rad")


if __name__ == "__main__":
    main()
