#!/usr/bin/env python3
"""Feedback->command reaction time on the wire, from a pcap of a socketcand connection.

Reads a pcap (tcpdump -i lo) of one or more TCP connections to the socketcand server port,
reassembles each direction's byte stream, splits it into socketcand messages and stamps each
message with the capture time of the packet that carried its last byte ('>'):

  server -> client  `< frame ID SEC.USEC HEXDATA >`   (the drive's frames)
  client -> server  `< send ID LEN B0 B1 ... >`       (the controller's frames)

ODrive fw 0.6, node N: the feedback of a cycle is Get_Encoder_Estimates (cmd 0x009) and
Get_Iq (cmd 0x014), frame id N<<5 | cmd; the gateway's sample is complete when both have come
since the last one, so the reaction time of a cycle is from the packet carrying the later of
the two to the packet carrying the next Set_Input_Torque (cmd 0x00E). Every complete cycle
counts: a cycle that got no command before the next cycle completed (the loop skipped it, or
was late) counts at the time from its completion to the next command, and is also counted as
unanswered ("unanswered N of M"; of those, "batched" came in one packet with the next cycle's
frames: the server sent them late, together, and no loop could have answered in between); answered_p50/p99 are the answered cycles alone, for
reference only, since leaving the skipped cycles out flatters a loop that skips. Further
commands before the next cycle (a loop catching up) are counted as unpaired, cycles missing a
frame as incomplete, cycles after the last command are left out. A command sent between the
two frames of a cycle ("split") means the loop paired frames of different cycles (the Iq of one
with the encoder of the next); for those, last_frame_to_command (from the latest feedback frame
of either kind) is the loop's own reaction time. Exactly-zero torques are
the start-up and stop commands and are left out.

Usage: wire_latency.py --port PORT [--node N] [--label L] [--json OUT] FILE.pcap [...]
       wire_latency.py --self-test    (the cycle counting on made-up streams; stdlib only)
"""
import argparse
import json
import struct
import sys

CMD_ENCODER, CMD_IQ, CMD_TORQUE, CMD_AXIS_STATE = 0x009, 0x014, 0x00E, 0x007


class Stream:
    """One direction of a TCP connection: in-order bytes, messages stamped by packet time."""

    def __init__(self):
        self.next_seq = None   # next byte we expect
        self.pending = {}      # out-of-order segments: seq -> (payload, time)
        self.buf = b""
        self.messages = []     # (time, packet index, text)
        self.gaps = 0          # holes in the capture (bytes never seen)

    def segment(self, seq, payload, t, index, syn=False):
        if syn:
            self.next_seq = (seq + 1) & 0xFFFFFFFF
            return
        if not payload:
            return
        if self.next_seq is None:       # capture started mid-connection
            self.next_seq = seq
        self.pending[seq] = (payload, t, index)
        self._drain()

    def _drain(self):
        while True:
            hit = None
            for seq in self.pending:
                offset = (self.next_seq - seq) & 0xFFFFFFFF
                if offset < len(self.pending[seq][0]):  # covers next_seq (or retransmit overlap)
                    hit = seq
                    break
            if hit is None:
                # Anything wholly old is a retransmission: drop it.
                for seq in [s for s in self.pending
                            if ((self.next_seq - s) & 0xFFFFFFFF) < 0x80000000]:
                    del self.pending[seq]
                if len(self.pending) > 64:  # a hole that will not fill: skip to the next data
                    seq = min(self.pending, key=lambda s: (s - self.next_seq) & 0xFFFFFFFF)
                    self.gaps += 1
                    self.buf = b""
                    self.next_seq = seq
                    continue
                return
            payload, t, index = self.pending.pop(hit)
            offset = (self.next_seq - hit) & 0xFFFFFFFF
            self._bytes(payload[offset:], t, index)
            self.next_seq = (self.next_seq + len(payload) - offset) & 0xFFFFFFFF

    def _bytes(self, data, t, index):
        self.buf += data
        while True:
            end = self.buf.find(b">")
            if end < 0:
                return
            start = self.buf.find(b"<")
            text = self.buf[start:end + 1] if 0 <= start < end else b""
            self.buf = self.buf[end + 1:]
            if text:
                self.messages.append((t, index, text.decode("ascii", "replace")))


def parse_message(text):
    """(kind, can id, data bytes, server stamp or None) of a socketcand message, or None."""
    words = text[1:-1].split()
    try:
        if len(words) >= 3 and words[0] == "frame":
            data = bytes.fromhex(words[3]) if len(words) > 3 else b""
            return "frame", int(words[1], 16), data, float(words[2])
        if len(words) >= 3 and words[0] == "send":
            n = int(words[2], 16)
            return "send", int(words[1], 16), bytes(int(b, 16) for b in words[3:3 + n]), None
    except ValueError:
        pass
    return None


def read_pcap(path, port):
    """{client port: (server->client Stream, client->server Stream)} of connections to `port`."""
    import dpkt   # here, so that --self-test needs only the standard library

    conns = {}
    with open(path, "rb") as f:
        try:
            reader = dpkt.pcap.Reader(f)
        except ValueError:
            f.seek(0)
            reader = dpkt.pcapng.Reader(f)
        link = reader.datalink()
        for index, (t, raw) in enumerate(reader):
            if link == dpkt.pcap.DLT_NULL or link == 0:
                ip = dpkt.loopback.Loopback(raw).data
            elif link == dpkt.pcap.DLT_LINUX_SLL:
                ip = dpkt.sll.SLL(raw).data
            else:
                ip = dpkt.ethernet.Ethernet(raw).data
            if not isinstance(ip, (dpkt.ip.IP, dpkt.ip6.IP6)) or not isinstance(ip.data, dpkt.tcp.TCP):
                continue
            tcp = ip.data
            if tcp.sport == port:
                client, direction = tcp.dport, 0
            elif tcp.dport == port:
                client, direction = tcp.sport, 1
            else:
                continue
            if tcp.flags & dpkt.tcp.TH_SYN and direction == 1 and not tcp.flags & dpkt.tcp.TH_ACK:
                conns[client] = (Stream(), Stream())   # a new connection on a reused port
            streams = conns.setdefault(client, (Stream(), Stream()))
            streams[direction].segment(tcp.seq, bytes(tcp.data), float(t), index,
                                       syn=bool(tcp.flags & dpkt.tcp.TH_SYN))
    return conns


def percentile(sorted_values, q):
    """Nearest-rank percentile of a sorted list."""
    if not sorted_values:
        return None
    rank = max(1, int(-(-q * len(sorted_values) // 1)))
    return sorted_values[min(rank, len(sorted_values)) - 1]


def analyse(server, client, node, rate_hz=1000.0):
    """Reaction times (µs) and counts for one connection."""
    enc_id, iq_id = node << 5 | CMD_ENCODER, node << 5 | CMD_IQ
    torque_id = node << 5 | CMD_TORQUE
    events = []
    for direction, stream in ((0, server), (1, client)):
        for seq, (t, index, text) in enumerate(stream.messages):
            parsed = parse_message(text)
            if parsed:
                events.append((index, seq, t, direction, parsed))
    # Capture order (both directions share one clock), then stream order within a packet.
    events.sort(key=lambda e: e[:2])
    # A cycle is one encoder and one Iq frame, in either order, whose server stamps lie within
    # half a period of each other; it is complete when the later of the two arrives.
    half_period_s = 0.5 / rate_hz
    pending = {}          # cmd id -> server stamp, of the cycle being assembled
    waiting = []          # (completion time, packet) of the cycles since the last command, oldest first
    latencies = []        # every cycle: its completion -> the next command, µs
    answered = []         # the cycles whose command came before the next cycle's completion
    unanswered, batched, unpaired, zero, incomplete = 0, 0, 0, 0, 0
    split = 0             # commands sent between the two frames of a cycle
    last_frame_t = None   # arrival of the latest encoder or Iq frame
    to_last_frame = []    # command time minus that (whatever the loop paired)
    frames_per_packet = {}
    started = False       # from the first non-zero torque on (start-up excluded)
    for index, _, t, direction, (kind, can_id, data, stamp) in events:
        if direction == 0 and kind == "frame":
            frames_per_packet[index] = frames_per_packet.get(index, 0) + 1
            if can_id in (enc_id, iq_id):
                if can_id in pending or any(abs(stamp - x) >= half_period_s for x in pending.values()):
                    incomplete += started and bool(pending)   # a frame whose partner never came
                    pending = {}
                pending[can_id] = stamp
                last_frame_t = t
                if len(pending) == 2:
                    waiting.append((t, index))
                    pending = {}
        elif direction == 1 and kind == "send" and can_id == torque_id:
            value = struct.unpack("<f", data[:4])[0] if len(data) >= 4 else 0.0
            if value == 0.0:
                zero += 1                      # the start-up and stop commands
                continue
            if not started:
                started, waiting = True, waiting[-1:]  # cycles before the loop ran do not count
            if pending:
                split += 1
            if last_frame_t is not None:
                to_last_frame.append((t - last_frame_t) * 1e6)
            if not waiting:
                unpaired += 1                  # a second command for one cycle (catching up)
                continue
            # Every cycle since the last command counts, at the time from its completion to
            # this command; all but the newest saw the next cycle complete first: unanswered.
            for done, _ in waiting:
                latencies.append((t - done) * 1e6)
            answered.append(latencies[-1])
            unanswered += len(waiting) - 1
            # Of those, the ones the server sent in one packet with the next cycle's: it sent
            # them late, together, and no loop could have answered in between.
            batched += sum(a[1] == b[1] for a, b in zip(waiting, waiting[1:]))
            waiting = []
    # Cycles after the last command (the loop's stop) have no command to time: left out.
    values = sorted(latencies)
    answered.sort()
    mean = sum(values) / len(values) if values else None
    multi = sum(1 for n in frames_per_packet.values() if n > 1)
    return {
        "count": len(values),
        "p50_us": percentile(values, 0.50),
        "p99_us": percentile(values, 0.99),
        "p999_us": percentile(values, 0.999),
        "max_us": values[-1] if values else None,
        "mean_us": mean,
        "unanswered_cycles": unanswered,
        "unanswered_batched_by_server": batched,
        "answered_p50_us": percentile(answered, 0.50),
        "answered_p99_us": percentile(answered, 0.99),
        "unpaired_commands": unpaired,
        "zero_torque_commands": zero,
        "commands_between_cycle_frames": split,
        "last_frame_to_command_p50_us": percentile(sorted(to_last_frame), 0.50),
        "last_frame_to_command_p99_us": percentile(sorted(to_last_frame), 0.99),
        "incomplete_cycles": incomplete,
        "server_packets_with_several_frames": multi,
        "capture_gaps": server.gaps + client.gaps,
    }


def self_test():
    """Checks the cycle counting on made-up streams: 1 ms cycles, encoder then Iq 10 µs later."""
    def run(commands, cycles=5, late=()):
        """`commands`: (time, torque); cycle k's frames come at k ms and k ms + 10 µs, those of
        a cycle in `late` in one packet with the next cycle's, at its Iq frame's time."""
        server, client = Stream(), Stream()
        events = []   # (capture time, order, direction, text): one packet per capture time
        for k in range(cycles):
            t = k * 1e-3
            arrive = (t, t + 10e-6)
            if k in late or k - 1 in late:   # both cycles' frames in the later one's packet
                arrive = ((k + (k in late)) * 1e-3 + 10e-6,) * 2
            events.append((arrive[0], len(events), 0, f"< frame 009 {t:.6f} 0000000000000000 >"))
            events.append((arrive[1], len(events), 0, f"< frame 014 {t + 10e-6:.6f} 0000000000000000 >"))
        for t, torque in commands:
            data = " ".join(f"{b:02X}" for b in struct.pack("<f", torque))
            events.append((t, len(events), 1, f"< send 00E 4 {data} >"))
        packets = {}
        for t, _, direction, text in sorted(events):
            index = packets.setdefault((t, direction), len(packets))
            (server, client)[direction].messages.append((t, index, text))
        return analyse(server, client, node=0)

    def check(what, result, **expected):
        got = {k: (round(result[k], 3) if isinstance(result[k], float) else result[k]) for k in expected}
        assert got == expected, f"{what}: expected {expected}, got {got}"

    # Every cycle answered 50 µs after its Iq frame; the zero start/stop torques are left out.
    every = [(0.5e-3, 0.0)] + [(k * 1e-3 + 60e-6, 0.25) for k in range(5)] + [(5.5e-3, 0.0)]
    check("all answered", run(every), count=5, unanswered_cycles=0, p50_us=50.0, max_us=50.0,
          zero_torque_commands=2, unpaired_commands=0)
    # Cycle 2 skipped: it counts at 1050 µs (its Iq -> cycle 3's command), and as unanswered.
    skip = [c for c in every if c[0] != 2e-3 + 60e-6]
    r = run(skip)
    check("one skipped", r, count=5, unanswered_cycles=1, max_us=1050.0, p50_us=50.0,
          answered_p99_us=50.0)
    # A loop catching up: cycle 2's command late (after cycle 3), then one for cycle 3.
    late = [c for c in skip if c[1] == 0.0 or c[0] != 3e-3 + 60e-6]
    late += [(3e-3 + 100e-6, 0.25), (3e-3 + 120e-6, 0.25)]
    check("catching up", run(late), count=5, unanswered_cycles=1, max_us=1090.0,
          unpaired_commands=1)
    # Cycle 2 sent late by the server, in one packet with cycle 3's Iq: unanswered, batched.
    check("batched", run(skip, late={2}), count=5, unanswered_cycles=1,
          unanswered_batched_by_server=1, max_us=50.0)
    check("not batched", r, unanswered_batched_by_server=0)
    # The cycles before the first non-zero torque do not count, the newest of them does.
    check("start", run([(k * 1e-3 + 60e-6, 0.25) for k in range(2, 5)]), count=3,
          unanswered_cycles=0, max_us=50.0)
    print("wire_latency.py self-test: ok")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pcap", nargs="*")
    ap.add_argument("--port", type=int, help="the socketcand server's TCP port")
    ap.add_argument("--node", type=int, default=0, help="ODrive node id (default 0)")
    ap.add_argument("--rate", type=float, default=1000.0, help="loop rate, Hz (default 1000)")
    ap.add_argument("--label", default="", help="a name for this measurement in the output")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--self-test", action="store_true", help="check the cycle counting and exit")
    args = ap.parse_args()
    if args.self_test:
        return self_test()
    if not args.pcap or args.port is None:
        ap.error("give --port and at least one pcap")
    results = []
    for path in args.pcap:
        for client, (server, client_stream) in read_pcap(path, args.port).items():
            r = analyse(server, client_stream, args.node, args.rate)
            if r["count"] == 0 and r["zero_torque_commands"] == 0:
                continue   # a connection without a control loop (status probe, etc.)
            r.update(label=args.label, pcap=path, client_port=client)
            results.append(r)
    print(f"{'label':<22}{'cycles':>7}{'p50 µs':>9}{'p99 µs':>9}{'max µs':>9}  {'unanswered':<16}"
          f"{'batched':>8}{'unpaired':>9}{'split':>7}")
    for r in results:
        fmt = lambda v: f"{v:>9.1f}" if v is not None else f"{'-':>9}"  # noqa: E731
        print(f"{r['label'] or r['client_port']:<22}{r['count']:>7}{fmt(r['p50_us'])}{fmt(r['p99_us'])}"
              f"{fmt(r['max_us'])}  {'%d of %d' % (r['unanswered_cycles'], r['count']):<16}"
              f"{r['unanswered_batched_by_server']:>8}"
              f"{r['unpaired_commands']:>9}{r['commands_between_cycle_frames']:>7}")
    print("(every cycle counts: an unanswered one at the time from it to the next command;"
          " batched: unanswered ones the server sent in one packet with the next cycle's)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=2)
    return 0 if results else 1


if __name__ == "__main__":
    sys.exit(main())
