"""Builds and parses moteus frames with the official moteus package (PyPI 1.1.1), as an
independent reference for the gateway's own codec (tests/tests/moteus_reference.rs).

Reads one JSON object on stdin:
  {"position": [case, ...], "current": [...], "query": [...], "stop": [...], "brake": [...],
   "replies": ["hex", ...]}
A command case is {"to": [destination, source, prefix], "query": [9 resolutions] or null, ...}
with resolutions 0-3 (int8, int16, int32, f32) and 4 for "not queried"; a position case adds
"res" (7 resolutions) and "values" (7 numbers, "nan" or null for an omitted field).
Prints one JSON object: for every command, [arbitration id, extended, brs, data hex]; for
every reply, its response registers as {register: value} ("nan" for NaN).
"""

import json
import math
import sys

import moteus
from moteus import multiplex as mp

QUERY_FIELDS = ["mode", "position", "velocity", "torque", "q_current", "d_current",
                "voltage", "temperature", "fault"]
POSITION_FIELDS = ["position", "velocity", "feedforward_torque", "kp_scale", "kd_scale",
                   "maximum_torque", "watchdog_timeout"]


def query_resolution(codes):
    qr = moteus.QueryResolution()
    for name, code in zip(QUERY_FIELDS, codes):
        setattr(qr, name, code)
    return qr


def number(value):
    return math.nan if value == "nan" else value


def address(controller, case):
    controller.id, controller.source_can_id, controller._can_prefix = case["to"]


def frame(transport, command):
    out = transport._command_to_frame(command)
    return [out.arbitration_id, out.is_extended_id, out.bitrate_switch, out.data.hex()]


def query_kwargs(case):
    if case["query"] is None:
        return {}
    return {"query_override": query_resolution(case["query"])}


def main():
    request = json.load(sys.stdin)
    controller = moteus.Controller(id=1)
    transport = moteus.Transport([])
    result = {}

    out = []
    for case in request["position"]:
        address(controller, case)
        pr = moteus.PositionResolution()
        for name, code in zip(POSITION_FIELDS, case["res"]):
            setattr(pr, name, code)
        controller.position_resolution = pr
        kwargs = {name: number(value)
                  for name, value in zip(POSITION_FIELDS, case["values"]) if value is not None}
        out.append(frame(transport, controller.make_position(**kwargs, **query_kwargs(case))))
    result["position"] = out

    out = []
    for case in request["current"]:
        address(controller, case)
        cr = moteus.moteus.CurrentResolution()
        cr.q_A = cr.d_A = case["res"]
        controller.current_resolution = cr
        q, d = case["values"]
        out.append(frame(transport, controller.make_current(q_A=q, d_A=d, **query_kwargs(case))))
    result["current"] = out

    for kind, make in [("stop", controller.make_stop), ("brake", controller.make_brake)]:
        out = []
        for case in request[kind]:
            address(controller, case)
            out.append(frame(transport, make(**query_kwargs(case))))
        result[kind] = out

    out = []
    for case in request["query"]:
        address(controller, case)
        out.append(frame(transport, controller.make_query(query_override=query_resolution(case["query"]))))
    result["query"] = out

    out = []
    for text in request["replies"]:
        parsed = moteus.parse_registers(bytes.fromhex(text))
        out.append({str(int(register)): ("nan" if isinstance(value, float) and math.isnan(value)
                                          else value)
                    for register, value in parsed.response.items()})
    result["replies"] = out

    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
