"""A VDA 5050 master control for the tests, written against the standard, not the adapter.

It connects to the broker with paho-mqtt, subscribes to every topic of its vehicles (argv[3]:
their topic prefixes `uagv/v2/MANUFACTURER/SERIAL`, comma-separated), and validates every
message a vehicle publishes against the official 2.1.0 JSON schemas
(services/fleet-adapter/schemas). It is driven by the Rust test over stdin/stdout, one JSON
object per line; "vehicle" (a serial number, default the first vehicle's) says which vehicle
a command is about:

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
  {"cmd": "all", "topic": "state"}                             every message of the vehicle
                                                              on the topic so far
  {"cmd": "summary"}                                           messages per vehicle and
                                                              topic, schema
                                                              failures
  {"cmd": "quit"}

TLS and credentials: MASTER_TLS_CA (with MASTER_TLS_CERT and MASTER_TLS_KEY for a client
certificate), MASTER_USER and MASTER_PASSWORD.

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
    prefixes = {}  # serial -> (prefix, manufacturer)
    for prefix in sys.argv[3].split(","):
        _, _, manufacturer, serial = prefix.split("/")
        prefixes[serial] = (prefix, manufacturer)
    first = next(iter(prefixes))
    schema_dir = sys.argv[4]
    validators = {}
    for t in SUBTOPICS:
        with open(os.path.join(schema_dir, t + ".schema")) as f:
            schema = json.load(f)
        cls = jsonschema.validators.validator_for(schema)
        cls.check_schema(schema)
        validators[t] = cls(schema, format_checker=cls.FORMAT_CHECKER)

    lock = threading.Condition()
    messages = []  # (index, serial, subtopic, dict, arrival)
    failures = []  # schema failures of vehicle messages
    counts = {}  # serial -> subtopic -> count
    header_ids = {}

    def on_message(_client, _userdata, msg):
        parts = msg.topic.split("/")
        if len(parts) != 5 or parts[3] not in prefixes:
            return
        serial, sub = parts[3], parts[4]
        if sub not in validators or sub in ("order", "instantActions"):
            return  # not the vehicle's (ours, or no VDA 5050 topic)
        arrival = time.monotonic()
        try:
            data = json.loads(msg.payload)
        except ValueError as e:
            with lock:
                failures.append(f"{serial} {sub}: not JSON: {e}")
            return
        errs = sorted(validators[sub].iter_errors(data), key=lambda e: list(e.path))
        with lock:
            for e in errs:
                failures.append(f"{serial} {sub} headerId {data.get('headerId')}: "
                                f"{'/'.join(map(str, e.path))}: {e.message}")
            c = counts.setdefault(serial, {})
            c[sub] = c.get(sub, 0) + 1
            messages.append((len(messages), serial, sub, data, arrival))
            lock.notify_all()

    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"test-master-{os.getpid()}")
    client.on_message = on_message
    client.on_connect = lambda c, *_: c.subscribe([(p + "/#", 1) for (p, _) in prefixes.values()])
    client.reconnect_delay_set(min_delay=0.2, max_delay=1)
    # TLS and credentials, when the test's broker wants them.
    if os.environ.get("MASTER_TLS_CA"):
        client.tls_set(ca_certs=os.environ["MASTER_TLS_CA"],
                       certfile=os.environ.get("MASTER_TLS_CERT"),
                       keyfile=os.environ.get("MASTER_TLS_KEY"))
    if os.environ.get("MASTER_USER"):
        client.username_pw_set(os.environ["MASTER_USER"], os.environ.get("MASTER_PASSWORD"))
    client.connect_async(host, port, keepalive=5)
    client.loop_start()

    def reply(obj):
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    def header(serial, topic):
        key = (serial, topic)
        header_ids[key] = header_ids.get(key, 0) + 1
        now = time.time()
        return {
            "headerId": header_ids[key],
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now))
            + f".{int(now * 1000) % 1000:03d}Z",
            "version": "2.1.0",
            "manufacturer": prefixes[serial][1],
            "serialNumber": serial,
        }

    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        req = json.loads(line)
        cmd = req["cmd"]
        serial = req.get("vehicle", first)
        if cmd == "quit":
            reply({"ok": True})
            break
        if cmd in ("publish", "publish_raw"):
            with lock:
                mark = len(messages) - 1
            if cmd == "publish":
                payload = dict(header(serial, req["topic"]))
                payload.update(req["payload"])
                # The payload's own header fields, if given, win (a test of a wrong serial).
                text = json.dumps(payload)
            else:
                text = req["text"]
            info = client.publish(prefixes[serial][0] + "/" + req["topic"], text, qos=0)
            info.wait_for_publish(timeout=5)
            reply({"ok": True, "t": time.monotonic(), "index": mark, "sent": text})
        elif cmd == "wait":
            deadline = time.monotonic() + float(req.get("timeout", 30))
            with lock:
                after = req.get("after", len(messages) - 1)
                found = None
                while found is None:
                    for (i, ser, sub, data, arrival) in messages[after + 1:]:
                        if ser == serial and sub == req["topic"] \
                                and eval(req.get("expr", "True"), {}, {"m": data}):
                            found = (i, data, arrival)
                            break
                    if found is None:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        lock.wait(min(left, 0.5))
                last = next((d for (_, ser, sub, d, _) in reversed(messages)
                             if ser == serial and sub == req["topic"]), None)
            if found is None:
                reply({"ok": False, "error": f"no {req['topic']} with {req.get('expr')} within "
                       f"{req.get('timeout', 30)} s", "last": last})
            else:
                reply({"ok": True, "index": found[0], "message": found[1], "t": found[2]})
        elif cmd == "now":
            with lock:
                mark = len(messages) - 1
            reply({"ok": True, "t": time.monotonic(), "index": mark})
        elif cmd == "all":
            # Every message of the vehicle on a topic (for checks over a whole run).
            with lock:
                reply({"ok": True, "messages": [d for (_, ser, sub, d, _) in messages
                                                if ser == serial and sub == req["topic"]]})
        elif cmd == "summary":
            with lock:
                reply({"ok": True, "counts": counts, "schema_failures": failures[:50],
                       "schema_failure_count": len(failures)})
        else:
            reply({"ok": False, "error": f"unknown command {cmd}"})
    client.loop_stop()


if __name__ == "__main__":
    main()
