// A Foxglove WebSocket client for the system test (tests/tests/foxglove.rs), independent of
// the gateway: @foxglove/ws-protocol speaks the protocol, ws carries it, ajv checks every
// message against the JSON Schema its channel advertised.
//
//   node foxglove_client.js ws://127.0.0.1:PORT
//
// It subscribes to every channel the server advertises, then takes one JSON request a line on
// stdin and answers each with one JSON line on stdout:
//   {"op":"count","seconds":S}          messages per topic over S s, the longest gaps, the last
//                                        message of each topic, schema failures so far
//   {"op":"get","names":[…]}            parameter values
//   {"op":"set","parameters":[…]}       set parameters: the values echoed, the statuses sent
//   {"op":"subscribe_params","names":[…]} then {"op":"updates"}: parameter updates received
//   {"op":"command","json":{…}}         publish a command on /canjoint/command: the status reply
//   {"op":"close"}
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { WebSocket } = require("ws");
const Ajv2020 = require("ajv/dist/2020").default;
const readline = require("readline");

const url = process.argv[2];
const REPLY_TIMEOUT_MS = 5000;
const COMMAND_TOPIC = "/canjoint/command";

const ajv = new Ajv2020({ allErrors: true });
// The integer formats schemars writes, checked; "double" is any JSON number.
const ranges = { uint8: 255, uint16: 65535, uint32: 4294967295, uint64: Number.MAX_SAFE_INTEGER * 4096, uint: Number.MAX_SAFE_INTEGER * 4096 };
for (const [name, max] of Object.entries(ranges)) {
  ajv.addFormat(name, { type: "number", validate: (x) => Number.isInteger(x) && x >= 0 && x <= max });
}
ajv.addFormat("double", { type: "number", validate: () => true });

const out = (value) => process.stdout.write(JSON.stringify(value) + "\n");
const decoder = new TextDecoder();

// The SDK names the protocol of @foxglove/ws-protocol's spec (inline schemas) foxglove.sdk.v1;
// the package's own name for it is offered too.
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });

const channels = new Map(); // channel id → {topic, validate}
const subscriptions = new Map(); // subscription id → channel id
let invalid = 0;
const errors = [];
let statuses = [];
let updates = [];
let window = null; // the count in progress
let serverInfo = null;
const waiters = []; // {match(event) → bool, resolve}

function awaitEvent(match, timeoutMs) {
  return new Promise((resolve) => {
    const waiter = { match, resolve };
    waiters.push(waiter);
    setTimeout(() => {
      const i = waiters.indexOf(waiter);
      if (i >= 0) {
        waiters.splice(i, 1);
        resolve(null);
      }
    }, timeoutMs);
  });
}

function notify(event) {
  for (let i = 0; i < waiters.length; i++) {
    if (waiters[i].match(event)) {
      const [waiter] = waiters.splice(i, 1);
      waiter.resolve(event);
      return;
    }
  }
}

client.on("serverInfo", (info) => {
  serverInfo = info;
  out({ event: "serverInfo", name: info.name, capabilities: info.capabilities, supportedEncodings: info.supportedEncodings });
});
client.on("error", (e) => out({ event: "error", error: String(e && e.message ? e.message : e) }));
client.on("close", () => {
  out({ event: "close" });
  process.exit(0);
});
client.on("status", (status) => {
  statuses.push({ level: status.level, message: status.message, id: status.id });
  notify({ kind: "status", status });
});
client.on("advertise", (advertised) => {
  for (const channel of advertised) {
    let validate = null;
    let schemaError = null;
    try {
      validate = ajv.compile(JSON.parse(channel.schema));
    } catch (e) {
      schemaError = String(e.message || e);
    }
    channels.set(channel.id, { topic: channel.topic, validate });
    const id = client.subscribe(channel.id);
    subscriptions.set(id, channel.id);
    out({
      event: "advertise",
      topic: channel.topic,
      encoding: channel.encoding,
      schemaName: channel.schemaName,
      schemaEncoding: channel.schemaEncoding,
      schema: channel.schema,
      schemaError,
    });
  }
});
client.on("parameterValues", (event) => {
  if (event.id === undefined) {
    updates.push(...event.parameters);
  }
  notify({ kind: "parameterValues", event });
});
client.on("message", (event) => {
  const channel = channels.get(subscriptions.get(event.subscriptionId));
  if (!channel) return;
  const text = decoder.decode(event.data);
  let value;
  try {
    value = JSON.parse(text);
  } catch (e) {
    invalid += 1;
    if (errors.length < 5) errors.push({ topic: channel.topic, error: "not JSON: " + e.message });
    return;
  }
  if (!channel.validate || !channel.validate(value)) {
    invalid += 1;
    if (errors.length < 5) {
      errors.push({ topic: channel.topic, error: channel.validate ? ajv.errorsText(channel.validate.errors) : "no schema", value });
    }
  }
  if (window) {
    const logMs = Number(event.timestamp / 1000000n);
    const now = Date.now();
    const seen = window.topics[channel.topic] || { n: 0, lastLogMs: null, lastArrivalMs: null, logGapMaxMs: 0, arrivalGapMaxMs: 0 };
    seen.n += 1;
    if (seen.lastLogMs !== null) seen.logGapMaxMs = Math.max(seen.logGapMaxMs, logMs - seen.lastLogMs);
    if (seen.lastArrivalMs !== null) seen.arrivalGapMaxMs = Math.max(seen.arrivalGapMaxMs, now - seen.lastArrivalMs);
    seen.lastLogMs = logMs;
    seen.lastArrivalMs = now;
    seen.last = value;
    seen.lagMs = now - logMs;
    window.topics[channel.topic] = seen;
  }
});

let commandChannel = null;
let nextId = 1;

async function handle(request) {
  switch (request.op) {
    case "count": {
      window = { start: Date.now(), topics: {} };
      await new Promise((r) => setTimeout(r, request.seconds * 1000));
      const done = window;
      window = null;
      const seconds = (Date.now() - done.start) / 1000;
      const topics = {};
      for (const [topic, seen] of Object.entries(done.topics)) {
        topics[topic] = { n: seen.n, log_gap_max_ms: seen.logGapMaxMs, arrival_gap_max_ms: seen.arrivalGapMaxMs, lag_ms: seen.lagMs, last: seen.last };
      }
      const report = { op: "count", seconds, topics, invalid, errors, statuses };
      statuses = [];
      return report;
    }
    case "get": {
      const id = "get-" + nextId++;
      const reply = awaitEvent((e) => e.kind === "parameterValues" && e.event.id === id, REPLY_TIMEOUT_MS);
      client.getParameters(request.names, id);
      const event = await reply;
      return { op: "get", values: event ? event.event.parameters : null };
    }
    case "set": {
      const id = "set-" + nextId++;
      statuses = [];
      const reply = awaitEvent((e) => e.kind === "parameterValues" && e.event.id === id, REPLY_TIMEOUT_MS);
      client.setParameters(request.parameters, id);
      const event = await reply;
      await new Promise((r) => setTimeout(r, 200));
      const report = { op: "set", values: event ? event.event.parameters : null, statuses };
      statuses = [];
      return report;
    }
    case "subscribe_params": {
      client.subscribeParameterUpdates(request.names);
      return { op: "subscribe_params" };
    }
    case "updates": {
      const report = { op: "updates", parameters: updates };
      updates = [];
      return report;
    }
    case "command": {
      if (commandChannel === null) {
        commandChannel = client.advertise({ topic: COMMAND_TOPIC, encoding: "json", schemaName: "canjoint.Command" });
        await new Promise((r) => setTimeout(r, 100));
      }
      const reply = awaitEvent((e) => e.kind === "status" && e.status.id === undefined && e.status.message.startsWith("{"), REPLY_TIMEOUT_MS);
      client.sendMessage(commandChannel, new TextEncoder().encode(JSON.stringify(request.json)));
      const event = await reply;
      return { op: "command", status: event ? { level: event.status.level, message: event.status.message } : null };
    }
    case "close": {
      client.close();
      return { op: "close" };
    }
    default:
      return { op: request.op, error: "unknown op" };
  }
}

// One request at a time, in order.
let queue = Promise.resolve();
readline.createInterface({ input: process.stdin }).on("line", (line) => {
  if (!line.trim()) return;
  queue = queue.then(async () => {
    let request;
    try {
      request = JSON.parse(line);
    } catch (e) {
      out({ error: "not JSON: " + e.message });
      return;
    }
    out(await handle(request));
  });
});
