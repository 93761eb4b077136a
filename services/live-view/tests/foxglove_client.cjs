// The official Foxglove client library, @foxglove/ws-protocol (over the `ws` package),
// offering the subprotocol it supports, FoxgloveClient.SUPPORTED_SUBPROTOCOL
// (foxglove.websocket.v1): the live view as an older Foxglove Studio or Lichtblick sees it.
//
//     NODE_PATH=target/node/node_modules node foxglove_client.cjs URL SECONDS TOPIC
//
// Reads serverInfo and the advertisements through the library, subscribes to TOPIC, counts
// its messages over SECONDS after the first one, and prints one JSON line:
// {"subprotocol", "server", "channels", "schema", "count", "seconds", "first"}.
// Exits 1 with a message on stderr on an error, or when nothing came within 20 s.
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, secondsArg, topic] = process.argv.slice(2);
if (!url || !secondsArg || !topic) {
  console.error("usage: foxglove_client.cjs URL SECONDS TOPIC");
  process.exit(2);
}
const seconds = Number(secondsArg);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const channels = new Map();
let server = null;
let subscribed = null;
let start = null;
let count = 0;
let first = null;

client.on("serverInfo", (info) => {
  server = info;
});
client.on("advertise", (advertised) => {
  for (const c of advertised) channels.set(c.id, c);
  const c = [...channels.values()].find((x) => x.topic === topic);
  if (c && subscribed === null) {
    subscribed = { id: client.subscribe(c.id), channel: c };
  }
});
client.on("message", ({ subscriptionId, data }) => {
  if (subscribed === null || subscriptionId !== subscribed.id) return;
  const now = Date.now();
  if (start === null) {
    start = now; // count from the first message on
    return;
  }
  count += 1;
  if (first === null) {
    first = JSON.parse(Buffer.from(data.buffer, data.byteOffset, data.byteLength).toString("utf8"));
  }
  if (now - start >= seconds * 1000) {
    console.log(
      JSON.stringify({
        subprotocol: ws.protocol,
        server: server && server.name,
        channels: channels.size,
        schema: subscribed.channel.schemaName,
        count,
        seconds: (now - start) / 1000,
        first,
      }),
    );
    process.exit(0);
  }
});
client.on("error", (e) => {
  console.error(`foxglove_client.cjs: ${e && e.message ? e.message : e}`);
  process.exit(1);
});
setTimeout(() => {
  console.error(`foxglove_client.cjs: ${count} messages on ${topic} within 20 s (server: ${JSON.stringify(server)}, channels: ${channels.size})`);
  process.exit(1);
}, 20000);
