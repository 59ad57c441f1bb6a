"""The gateway's ROS 2 side, read and written by independent implementations: Zenoh's Python
API for the transport and the pure-Python `rosbags` package for the CDR bytes and the type
hashes.

Usage: ros2_joint_state.py ENDPOINT DOMAIN NAMESPACE [TOPIC]

It subscribes to `<DOMAIN>/<NAMESPACE>/<TOPIC>/**` (rmw_zenoh's key for the topic
`/<NAMESPACE>/<TOPIC>`; TOPIC is `joint_states` unless given, or `external_torque`, both
`sensor_msgs/msg/JointState`) and decodes 50 samples with rosbags. On `joint_states` it then
publishes a `std_msgs/msg/Float64MultiArray` position command, encoded by rosbags, 10 mrad from
where the joint is, for one second at 50 Hz, and reads where the joint went. One JSON line on
stdout says what it saw; the Rust test judges it.
"""

import json
import struct
import sys
import threading
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

JOINT_STATE = "sensor_msgs/msg/JointState"
ARRAY = "std_msgs/msg/Float64MultiArray"
SAMPLES = 50
MOVE_RAD = 0.01


def dds_name(typename):
    """rmw_zenoh's type chunk: sensor_msgs/msg/JointState -> sensor_msgs::msg::dds_::JointState_"""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def attachment(seq, gid):
    """rmw_zenoh's attachment: sequence number, source time (ns), a 16-byte gid, each as
    Zenoh's serializer writes it (little-endian i64, i64, then a length-prefixed array)."""
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


def main():
    endpoint, domain, namespace = sys.argv[1], sys.argv[2], sys.argv[3]
    topic = sys.argv[4] if len(sys.argv) > 4 else "joint_states"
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
                            sample.attachment.to_bytes() if sample.attachment else b"",
                            time.time_ns()))

    sub = session.declare_subscriber(f"{domain}/{namespace}/{topic}/**", on_sample)
    give_up = time.monotonic() + 20
    while time.monotonic() < give_up:
        with lock:
            if len(samples) >= SAMPLES:
                break
        time.sleep(0.02)
    with lock:
        seen = samples[:SAMPLES]
    if not seen:
        print(json.dumps({"error": f"no {topic} sample within 20 s"}), flush=True)
        return
    key = seen[0][0]
    messages = [store.deserialize_cdr(payload, JOINT_STATE) for _, payload, _, _ in seen]
    last = messages[-1]
    sequences = [struct.unpack_from("<q", a)[0] if len(a) >= 8 else None for _, _, a, _ in seen]
    stamps_ns = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in messages]
    report = {
        "samples": len(seen),
        "key": key,
        "key_type": key.split("/")[-2],
        "key_hash": key.split("/")[-1],
        "rosbags_type": dds_name(JOINT_STATE),
        "rosbags_hash": store.hash_rihs01(JOINT_STATE),
        "names": list(last.name),
        "frame_id": last.header.frame_id,
        "lengths": [len(last.position), len(last.velocity), len(last.effort)],
        "position_rad": float(last.position[0]) if len(last.position) else None,
        "effort_min_nm": min(float(e) for m in messages for e in m.effort),
        "effort_max_nm": max(float(e) for m in messages for e in m.effort),
        "all_finite": all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
                          and np.isfinite(m.effort).all() for m in messages),
        "attachment_lengths": sorted({len(a) for _, _, a, _ in seen}),
        "sequences_increase": all(b is not None and a is not None and b > a
                                  for a, b in zip(sequences, sequences[1:])),
        "stamp_age_max_s": max((arrived - stamp) / 1e9
                               for (_, _, _, arrived), stamp in zip(seen, stamps_ns)),
        "stamps_increase": all(b > a for a, b in zip(stamps_ns, stamps_ns[1:])),
    }

    if topic == "joint_states":
        report.update(command_the_joint(session, store, domain, namespace, samples, lock,
                                        report["position_rad"]))
    sub.undeclare()
    session.close()
    print(json.dumps(report), flush=True)


def command_the_joint(session, store, domain, namespace, samples, lock, position_rad):
    """Publishes the position command and says where the joint went."""
    array_hash = store.hash_rihs01(ARRAY)
    command_key = f"{domain}/{namespace}/position_command/{dds_name(ARRAY)}/{array_hash}"
    publisher = session.declare_publisher(command_key)
    Array = store.types[ARRAY]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    target = position_rad + MOVE_RAD
    message = Array(layout=Layout(dim=[], data_offset=0), data=np.array([target], dtype=np.float64))
    payload = bytes(store.serialize_cdr(message, ARRAY))
    gid = bytes(range(16))
    for seq in range(1, 51):
        publisher.put(payload, attachment=attachment(seq, gid))
        time.sleep(0.02)
    with lock:
        latest = samples[-1]
    reached = store.deserialize_cdr(latest[1], JOINT_STATE)
    publisher.undeclare()
    return {
        "command_key": command_key,
        "command_bytes": payload.hex(),
        "target_rad": target,
        "reached_rad": float(reached.position[0]),
    }


if __name__ == "__main__":
    main()
