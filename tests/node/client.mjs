// A Foxglove WebSocket client that wpt did not write: Foxglove's own protocol client
// (@foxglove/ws-protocol) over `ws`, as the Foxglove app speaks it. It subscribes to every
// channel the server advertises, for SECONDS, and checks each message against its schema:
// protobuf channels decoded (protobufjs) with the schema the server sent, then validated
// against Foxglove's own JSON schemas (@foxglove/schemas); JSON channels validated against
// the schema the server advertised (ajv). Prints one JSON object: per topic, the schema, the
// count, the invalid count and the first error (and a JSON channel's newest message).
//
// Each topic's first and last log time (s) are printed too. With --stall it subscribes, then
// stops reading its socket (a client that has frozen): the server must drop it or sample.
//
//   node client.mjs ws://127.0.0.1:8765 SECONDS [--stall]
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import Ajv from "ajv";
import * as schemas from "@foxglove/schemas/jsonschema.js";

const { FoxgloveClient } = wsProtocol;
const [url, secondsText, mode] = process.argv.slice(2);
const stall = mode === "--stall";
const seconds = Number(secondsText ?? "5");
const ajv = new Ajv({ strict: false, allErrors: false });
const topics = {};
const decoders = new Map();

const snake = (key) => key.replace(/[A-Z]/g, (c) => `_${c.toLowerCase()}`);

function asFoxgloveJson(value) {
  // protobufjs's object of a message in the shape of Foxglove's JSON schemas: its field names
  // (camelCase in protobufjs) in the schemas' snake_case, and google.protobuf.Timestamp and
  // Duration {seconds, nanos} as Foxglove's {sec, nsec}
  if (Array.isArray(value)) return value.map(asFoxgloveJson);
  if (value === null || typeof value !== "object") return value;
  const keys = Object.keys(value);
  if (keys.length === 2 && "seconds" in value && "nanos" in value) {
    return { sec: Number(value.seconds), nsec: value.nanos };
  }
  return Object.fromEntries(keys.map((k) => [snake(k), asFoxgloveJson(value[k])]));
}

function decoderFor(channel) {
  if (channel.encoding === "json") {
    const validate = ajv.compile(JSON.parse(channel.schema));
    return (data) => {
      const obj = JSON.parse(new TextDecoder().decode(data));
      return [validate(obj), validate.errors, obj];
    };
  }
  if (channel.encoding !== "protobuf") throw new Error(`unexpected encoding ${channel.encoding}`);
  const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, "base64"));
  const type = protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
  const name = channel.schemaName.replace(/^foxglove\./, "");
  const jsonSchema = schemas[name];
  if (!jsonSchema) throw new Error(`no Foxglove JSON schema for ${channel.schemaName}`);
  const validate = ajv.compile(jsonSchema);
  return (data) => {
    const msg = type.decode(data);
    const obj = asFoxgloveJson(
      type.toObject(msg, { longs: Number, enums: Number, bytes: String, defaults: true }),
    );
    return [validate(obj), validate.errors];
  };
}

// The SDK's server speaks the protocol as "foxglove.sdk.v1", the same protocol as
// "foxglove.websocket.v1" under a new name (Foxglove's discussion #1131); since ws-protocol
// 0.7.5 the client leaves the subprotocol to the WebSocket it is given (ws-protocol #916).
const socket = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws: socket });
const byId = new Map();
let failed = null;
client.on("error", (e) => {
  failed = String(e?.message ?? e);
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    try {
      decoders.set(ch.id, decoderFor(ch));
    } catch (e) {
      failed = `${ch.topic}: ${e.message}`;
      continue;
    }
    topics[ch.topic] ??= { schema: ch.schemaName, encoding: ch.encoding, count: 0, invalid: 0 };
    const sub = client.subscribe(ch.id);
    byId.set(sub, ch);
  }
  if (stall) setTimeout(() => socket._socket?.pause(), 300); // read nothing more
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = byId.get(subscriptionId);
  if (!ch) return;
  const t = topics[ch.topic];
  t.count += 1;
  const seconds = Number(timestamp) / 1e9;
  t.first ??= seconds;
  t.last = seconds;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let ok, errors, obj;
  try {
    [ok, errors, obj] = decoders.get(ch.id)(bytes);
    if (obj !== undefined) t.last_message = obj; // a JSON channel's newest message
  } catch (e) {
    ok = false;
    errors = String(e);
  }
  if (!ok) {
    t.invalid += 1;
    t.error ??= JSON.stringify(errors).slice(0, 300);
  }
});
setTimeout(() => {
  console.log(JSON.stringify({ error: failed, topics }));
  client.close();
  process.exit(0);
}, seconds * 1000);
