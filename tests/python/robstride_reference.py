"""Packs RobStride / CyberGear operation-control frames and reads feedback frames with
robstride-dynamics (PyPI 0.0.1) and CyberGearDriver (PyPI 0.2.0), as independent references
for the gateway's codec (tests/tests/robstride_reference.rs).

Reads one JSON object on stdin:
  {"ranges": {model: [p, v, t, kp, kd]}, "control": [[model, motor, p, v, kp, kd, t], ...],
   "feedback": [[model, id, hex], ...], "cyber_control": [[p, v, t, kp, kd], ...],
   "cyber_feedback": [[id, hex], ...]}
Both packages' range tables are replaced by the request's, so what is compared is the packing;
their own tables are printed too. Prints frames as [id, hex] and feedback as [p, v, t, temp].
"""

import json
import sys

import can
import CyberGearDriver.motor_controller as cg
from robstride_dynamics import bus as rs_bus
from robstride_dynamics.bus import Motor, RobstrideBus


class Capture:
    def __init__(self):
        self.frames = []
        self.pending = None

    def send(self, message):
        self.frames.append([int(message.arbitration_id), bytes(message.data).hex()])

    def recv(self, timeout=None):
        return self.pending

    def shutdown(self):
        pass


def main():
    # The packages print warnings: keep them off the JSON.
    out = sys.stdout
    sys.stdout = sys.stderr
    request = json.load(sys.stdin)
    tables = [rs_bus.MODEL_MIT_POSITION_TABLE, rs_bus.MODEL_MIT_VELOCITY_TABLE,
              rs_bus.MODEL_MIT_TORQUE_TABLE, rs_bus.MODEL_MIT_KP_TABLE, rs_bus.MODEL_MIT_KD_TABLE]
    own = {model: [float(table[model]) for table in tables] for model in tables[0]}
    for model, values in request["ranges"].items():
        for table, value in zip(tables, values):
            table[model] = value
    motors = {model: Motor(id=1, model=model) for model in request["ranges"]}
    bus = RobstrideBus("none", motors)
    capture = Capture()
    bus.channel_handler = capture
    for model, motor, p, v, kp, kd, t in request["control"]:
        bus.motors[model].id = motor
        bus.write_operation_frame(model, p, kp, kd, v, t)
    control = capture.frames
    feedback = []
    for model, arbitration_id, text in request["feedback"]:
        capture.pending = can.Message(arbitration_id=arbitration_id, is_extended_id=True,
                                      data=bytes.fromhex(text))
        bus.motors[model].id = (arbitration_id >> 8) & 0xFF
        feedback.append([float(x) for x in bus.receive_status_frame(model)])

    cg.time.sleep = lambda _s: None
    cg.P_MIN, cg.P_MAX = -request["cyber_p"], request["cyber_p"]
    cyber_frames = []
    motor = cg.CyberGearMotor(127, send_message=lambda m: cyber_frames.append(
        [m.arbitration_id, bytes(m.data).hex()]), host_id=0)
    for p, v, t, kp, kd in request["cyber_control"]:
        motor.control(p, v, t, kp, kd)
    cyber_feedback = []
    for arbitration_id, text in request["cyber_feedback"]:
        motor.message_received(can.Message(arbitration_id=arbitration_id, is_extended_id=True,
                                           data=bytes.fromhex(text)))
        s = motor.state
        cyber_feedback.append([s["position"], s["velocity"], s["torque"], s["temperature"]])

    json.dump({"own_tables": own, "control": control, "feedback": feedback,
               "cyber_control": cyber_frames, "cyber_feedback": cyber_feedback}, out)
    out.flush()


if __name__ == "__main__":
    main()
