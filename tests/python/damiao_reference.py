"""Packs and unpacks Damiao MIT frames with the damiao-motor package, as an independent
reference for the gateway's own codec (tests/tests/damiao_reference.rs).

Reads one JSON object on stdin:
  {"motor_type": "4310", "commands": [[pos, vel, kp, kd, torque], ...], "replies": ["hex", ...]}
and prints one JSON object: the command frames it packs (hex), the replies it unpacks, its
special frames and its motor-type limit table.
"""

import json
import sys

from damiao_motor import MOTOR_TYPE_PRESETS, DaMiaoMotor


def main():
    request = json.load(sys.stdin)
    # No bus: packing and unpacking never touch it.
    motor = DaMiaoMotor(motor_id=1, feedback_id=0x11, bus=None, motor_type=request["motor_type"])
    commands = [
        motor.encode_cmd_msg(pos=p, vel=v, torq=t, kp=kp, kd=kd).hex().upper()
        for p, v, kp, kd, t in request["commands"]
    ]
    replies = []
    for text in request["replies"]:
        state = motor.decode_sensor_feedback(bytes.fromhex(text))
        replies.append(
            {
                "can_id": state["can_id"],
                "status_code": state["status_code"],
                "pos": state["pos"],
                "vel": state["vel"],
                "torq": state["torq"],
                "t_mos": state["t_mos"],
                "t_rotor": state["t_rotor"],
            }
        )
    special = {
        "enable": DaMiaoMotor.encode_enable_msg().hex().upper(),
        "disable": DaMiaoMotor.encode_disable_msg().hex().upper(),
        "zero": DaMiaoMotor.encode_save_position_zero_msg().hex().upper(),
        "clear_error": DaMiaoMotor.encode_clear_error_msg().hex().upper(),
    }
    presets = {
        name: [limits["p_max"], limits["v_max"], limits["t_max"]]
        for name, limits in MOTOR_TYPE_PRESETS.items()
    }
    json.dump(
        {"commands": commands, "replies": replies, "special": special, "presets": presets},
        sys.stdout,
    )


if __name__ == "__main__":
    main()
