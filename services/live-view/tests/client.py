"""An independent Foxglove WebSocket client (Python `websockets`).

It speaks the Foxglove WebSocket protocol (foxglove/ws-protocol) under the subprotocol name
it is given: `foxglove.websocket.v1`, the protocol's own name, which older clients offer
alone, or `foxglove.sdk.v1`, the name the `foxglove` crate's server negotiates for the same
protocol (the same serverInfo, advertise and subscribe operations and binary message data).
It offers only that one name and fails if the server chooses another.

    client.py URL SECONDS TOPIC[,TOPIC...]|all SUBPROTOCOL

Connects to URL, reads serverInfo and the advertised channels, subscribes to the given topics
(or every channel), counts the messages of each over SECONDS after the first one arrived, and
prints one JSON line: {"subprotocol": ..., "server": serverInfo, "channels": [...],
"counts": {topic: n}, "seconds": s, "first": {topic: the first message's JSON},
"timestamps": {topic: [ns...]}}.
Exit status 1 with a message on stderr when the server does not speak the protocol.
"""

import asyncio
import json
import struct
import sys
import time

import websockets

OP_MESSAGE_DATA = 0x01


async def run(url, seconds, wanted, subprotocol):
    async with websockets.connect(
        url, subprotocols=[subprotocol], max_size=None, open_timeout=10
    ) as ws:
        if ws.subprotocol != subprotocol:
            sys.exit(f"client.py: server chose subprotocol {ws.subprotocol!r}")
        server = None
        channels = {}
        # serverInfo first, then the advertisements (one or more advertise ops).
        deadline = time.monotonic() + 10
        while server is None or not channels:
            left = deadline - time.monotonic()
            if left <= 0:
                sys.exit(f"client.py: no serverInfo/advertise within 10 s "
                         f"(serverInfo: {server}, channels: {len(channels)})")
            msg = await asyncio.wait_for(ws.recv(), left)
            if isinstance(msg, bytes):
                continue
            m = json.loads(msg)
            if m.get("op") == "serverInfo":
                server = m
            elif m.get("op") == "advertise":
                if server is None:
                    sys.exit("client.py: advertise before serverInfo")
                for c in m["channels"]:
                    channels[c["id"]] = c
        # Give the server a moment to advertise every channel (it may split them).
        try:
            while True:
                msg = await asyncio.wait_for(ws.recv(), 0.5)
                if isinstance(msg, str):
                    m = json.loads(msg)
                    if m.get("op") == "advertise":
                        for c in m["channels"]:
                            channels[c["id"]] = c
        except asyncio.TimeoutError:
            pass
        by_topic = {c["topic"]: c for c in channels.values()}
        topics = sorted(by_topic) if wanted == ["all"] else wanted
        missing = [t for t in topics if t not in by_topic]
        if missing:
            sys.exit(f"client.py: not advertised: {missing} (advertised: {sorted(by_topic)})")
        subs = {i + 1: t for i, t in enumerate(topics)}
        await ws.send(json.dumps({
            "op": "subscribe",
            "subscriptions": [{"id": i, "channelId": by_topic[t]["id"]} for i, t in subs.items()],
        }))
        counts = {t: 0 for t in topics}
        first = {}
        stamps = {t: [] for t in topics}
        start = None
        end = None
        while True:
            now = time.monotonic()
            if start is not None and now >= end:
                break
            timeout = 15 if start is None else end - now
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout)
            except asyncio.TimeoutError:
                if start is None:
                    sys.exit(f"client.py: no message on {topics} within 15 s")
                break
            except websockets.exceptions.ConnectionClosed as e:
                # The server went away: report what came until then (the counts show it).
                print(f"client.py: connection closed: {e}", file=sys.stderr)
                break
            if not isinstance(msg, bytes) or not msg or msg[0] != OP_MESSAGE_DATA:
                continue
            sub, log_time = struct.unpack_from("<IQ", msg, 1)
            topic = subs.get(sub)
            if topic is None:
                continue
            if start is None:
                start = time.monotonic()
                end = start + seconds
                continue  # count from the first message on: not the time to the first
            counts[topic] += 1
            stamps[topic].append(log_time)
            if topic not in first:
                first[topic] = json.loads(msg[13:].decode("utf-8"))
        print(json.dumps({
            "subprotocol": ws.subprotocol,
            "server": server,
            "channels": sorted(channels.values(), key=lambda c: c["id"]),
            "counts": counts,
            "seconds": seconds,
            "first": first,
            "timestamps": stamps,
        }), flush=True)


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    url, seconds, topics = sys.argv[1], float(sys.argv[2]), sys.argv[3].split(",")
    asyncio.run(run(url, seconds, topics, sys.argv[4]))


if __name__ == "__main__":
    main()
