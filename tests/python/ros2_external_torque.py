"""The gateway's ROS 2 external-torque topic, read by independent implementations: Zenoh's
Python API for the transport and the pure-Python `rosbags` package for the CDR bytes and the
type hash.

Usage: ros2_external_torque.py ENDPOINT DOMAIN NAMESPACE

It subscribes to `<DOMAIN>/<NAMESPACE>/external_torque/**` (rmw_zenoh's key for the topic
`/<NAMESPACE>/external_torque`) and decodes 50 samples as `sensor_msgs/msg/JointState` with
rosbags. One JSON line on stdout says what it saw; the Rust test judges it.
"""

import json
import struct
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

JOINT_STATE = "sensor_msgs/msg/JointState"
SAMPLES = 50


def dds_name(typename):
    """rmw_zenoh's type chunk: sensor_msgs/msg/JointState -> sensor_msgs::msg::dds_::JointState_"""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def main():
    endpoint, domain, namespace = sys.argv[1], sys.argv[2], sys.argv[3]
    store = get_typestore(Stores.ROS2_JAZZY)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    zenoh.init_log_from_env_or("error")
    session = zenoh.open(conf)

    samples = []
    lock = threading.Lock()

    def on_sample(sample):
        with lock:
            samples.append((str(sample.key_expr), sample.payload.to_bytes(),
                            sample.attachment.to_bytes() if sample.attachment else b""))

    sub = session.declare_subscriber(f"{domain}/{namespace}/external_torque/**", on_sample)
    give_up = time.monotonic() + 20
    while time.monotonic() < give_up:
        with lock:
            if len(samples) >= SAMPLES:
                break
        time.sleep(0.02)
    sub.undeclare()
    session.close()
    with lock:
        seen = samples[:SAMPLES]
    if not seen:
        print(json.dumps({"error": "no external_torque sample within 20 s"}), flush=True)
        return
    key = seen[0][0]
    messages = [store.deserialize_cdr(payload, JOINT_STATE) for _, payload, _ in seen]
    efforts = [float(m.effort[0]) for m in messages]
    sequences = [struct.unpack_from("<q", a)[0] if len(a) >= 8 else None for _, _, a in seen]
    print(json.dumps({
        "samples": len(seen),
        "key_type": key.split("/")[-2],
        "key_hash": key.split("/")[-1],
        "rosbags_type": dds_name(JOINT_STATE),
        "rosbags_hash": store.hash_rihs01(JOINT_STATE),
        "names": list(messages[-1].name),
        "lengths": [len(messages[-1].position), len(messages[-1].velocity),
                    len(messages[-1].effort)],
        "effort_min_nm": min(efforts),
        "effort_max_nm": max(efforts),
        "attachment_lengths": sorted({len(a) for _, _, a in seen}),
        "sequences_increase": all(b is not None and a is not None and b > a
                                  for a, b in zip(sequences, sequences[1:])),
    }), flush=True)


if __name__ == "__main__":
    main()
