"""A VDA 5050 master control for the tests, written against the standard, not the adapter.

It connects to the broker with paho-mqtt, subscribes to every topic of one vehicle, and
validates every message the vehicle publishes against the official 2.1.0 JSON schemas
(services/fleet-adapter/schemas). It is driven by the Rust test over stdin/stdout, one JSON
object per line:

  {"cmd": "publish", "topic": "order", "payload": {...}}      publish (headerId, timestamp,
                                                              version, manufacturer and
                                                              serialNumber are filled in)
  {"cmd": "publish_raw", "topic": "order", "text": "..."}     publish bytes as given
  {"cmd": "wait", "topic": "state", "expr": "...", "timeout": 30, "after": N}
        waits for a message on `topic` (index > after; default: the messages from now on)
        for which the Python expression `expr` is true of it (`m`, a dict); replies with the
        message, its index and the time it arrived
  {"cmd": "now"}                                               the master's clock and the
                                                              index of the last message
  {"cmd": "summary"}                                           messages per topic, schema
                                                              failures
  {"cmd": "quit"}

Replies: {"ok": true, ...} or {"ok": false, "error": "..."}. Times are time.monotonic().
"publish" and "now" reply with "index", the last message's index before them: a wait with
that "after" sees every answer to what follows, however fast it comes.
"""

import json
import os
import sys
import threading
import time

import jsonschema
import paho.mqtt.client as mqtt

SUBTOPICS = ["order", "instantActions", "state", "visualization", "connection", "factsheet"]


def main():
    host, port = sys.argv[1], int(sys.argv[2])
    prefix = sys.argv[3]  # uagv/v2/MANUFACTURER/SERIAL
    schema_dir = sys.argv[4]
    _, _, manufacturer, serial = prefix.split("/")
    validators = {}
    for t in SUBTOPICS:
        with open(os.path.join(schema_dir, t + ".schema")) as f:
            schema = json.load(f)
        cls = jsonschema.validators.validator_for(schema)
        cls.check_schema(schema)
        validators[t] = cls(schema, format_checker=cls.FORMAT_CHECKER)

    lock = threading.Condition()
    messages = []  # (index, topic, dict, arrival)
    failures = []  # schema failures of vehicle messages
    counts = {}
    header_ids = {}

    def on_message(_client, _userdata, msg):
        sub = msg.topic[len(prefix) + 1:]
        if sub not in validators or sub in ("order", "instantActions"):
            return  # not the vehicle's (ours, or no VDA 5050 topic)
        arrival = time.monotonic()
        try:
            data = json.loads(msg.payload)
        except ValueError as e:
            with lock:
                failures.append(f"{sub}: not JSON: {e}")
            return
        errs = sorted(validators[sub].iter_errors(data), key=lambda e: list(e.path))
        with lock:
            for e in errs:
                failures.append(f"{sub} headerId {data.get('headerId')}: "
                                f"{'/'.join(map(str, e.path))}: {e.message}")
            counts[sub] = counts.get(sub, 0) + 1
            messages.append((len(messages), sub, data, arrival))
            lock.notify_all()

    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"test-master-{os.getpid()}")
    client.on_message = on_message
    client.on_connect = lambda c, *_: c.subscribe(prefix + "/#", qos=1)
    client.reconnect_delay_set(min_delay=0.2, max_delay=1)
    client.connect_async(host, port, keepalive=5)
    client.loop_start()

    def reply(obj):
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    def header(topic):
        header_ids[topic] = header_ids.get(topic, 0) + 1
        now = time.time()
        return {
            "headerId": header_ids[topic],
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now))
            + f".{int(now * 1000) % 1000:03d}Z",
            "version": "2.1.0",
            "manufacturer": manufacturer,
            "serialNumber": serial,
        }

    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        req = json.loads(line)
        cmd = req["cmd"]
        if cmd == "quit":
            reply({"ok": True})
            break
        if cmd in ("publish", "publish_raw"):
            with lock:
                mark = len(messages) - 1
            if cmd == "publish":
                payload = dict(header(req["topic"]))
                payload.update(req["payload"])
                # The payload's own header fields, if given, win (a test of a wrong serial).
                text = json.dumps(payload)
            else:
                text = req["text"]
            info = client.publish(prefix + "/" + req["topic"], text, qos=0)
            info.wait_for_publish(timeout=5)
            reply({"ok": True, "t": time.monotonic(), "index": mark, "sent": text})
        elif cmd == "wait":
            deadline = time.monotonic() + float(req.get("timeout", 30))
            with lock:
                after = req.get("after", len(messages) - 1)
                found = None
                while found is None:
                    for (i, sub, data, arrival) in messages[after + 1:]:
                        if sub == req["topic"] and eval(req.get("expr", "True"), {}, {"m": data}):
                            found = (i, data, arrival)
                            break
                    if found is None:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        lock.wait(min(left, 0.5))
                last = next((d for (_, s, d, _) in reversed(messages) if s == req["topic"]), None)
            if found is None:
                reply({"ok": False, "error": f"no {req['topic']} with {req.get('expr')} within "
                       f"{req.get('timeout', 30)} s", "last": last})
            else:
                reply({"ok": True, "index": found[0], "message": found[1], "t": found[2]})
        elif cmd == "now":
            with lock:
                mark = len(messages) - 1
            reply({"ok": True, "t": time.monotonic(), "index": mark})
        elif cmd == "summary":
            with lock:
                reply({"ok": True, "counts": counts, "schema_failures": failures[:50],
                       "schema_failure_count": len(failures)})
        else:
            reply({"ok": False, "error": f"unknown command {cmd}"})
    client.loop_stop()


if __name__ == "__main__":
    main()
