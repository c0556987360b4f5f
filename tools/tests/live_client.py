#!/usr/bin/env python3
"""An independent foxglove.websocket.v1 (foxglove.sdk.v1) client for Kestrel's ground link.

Written against the protocol's specification with the `websockets` package, and
decoding with mcap-ros2-support's CDR decoder: none of Kestrel's code.

  live_client.py check URL LOG    subscribe to every ros2msg channel, collect until the
                                  server closes, then compare with the run's MCAP log
  live_client.py stall URL        subscribe to everything, read nothing until a line
                                  arrives on stdin, then count what is still delivered
                                  until the server closes
  live_client.py garbage URL      send malformed JSON, then see whether the server still
                                  answers a second, well-behaved client

Prints one JSON object on stdout.
"""
import asyncio
import json
import struct
import sys
import time

import websockets
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

# foxglove.sdk.v1 is foxglove.websocket.v1 renamed (the same messages); the Foxglove
# SDK's server negotiates only the new name, so the client offers both.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
# Topics whose values the check compares tick by tick.
COMPARED = ("plant/truth", "ctrl/actuator", "ctrl/attitude_setpoint", "nav/position")


def plain(v):
    """A decoded ROS 2 message as nested dicts and lists."""
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    slots = getattr(v, "__slots__", None)
    if slots:
        return {k: plain(getattr(v, k)) for k in slots}
    if hasattr(v, "__dict__"):
        return {k: plain(x) for k, x in vars(v).items() if not k.startswith("_")}
    return v


async def handshake(ws):
    """serverInfo, then the advertised channels (they may come in several messages)."""
    info = json.loads(await ws.recv())
    assert info["op"] == "serverInfo", info
    channels = {}
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            m = await asyncio.wait_for(ws.recv(), timeout=0.5)
        except asyncio.TimeoutError:
            if channels:
                break
            continue
        if isinstance(m, bytes):
            continue
        msg = json.loads(m)
        if msg["op"] == "advertise":
            for c in msg["channels"]:
                channels[c["id"]] = c
    return info, channels


async def check(url, log):
    factory = DecoderFactory()
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        info, channels = await handshake(ws)
        subs, decoders, schemas, requests = {}, {}, {}, []
        for cid, c in channels.items():
            schemas[c["topic"]] = (c["encoding"], c.get("schemaEncoding"), c["schemaName"])
            if c.get("schemaEncoding") != "ros2msg":
                continue
            sid = len(subs) + 1
            subs[sid] = c["topic"]
            requests.append({"id": sid, "channelId": cid})
            schema = Schema(id=cid, name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode())
            decoders[sid] = factory.decoder_for(c["encoding"], schema)
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": requests}))
        live = {t: {} for t in subs.values()}
        try:
            async for m in ws:
                if isinstance(m, bytes) and m[0] == 0x01:
                    sid, _t = struct.unpack_from("<IQ", m, 1)
                    msg = decoders[sid](m[13:])
                    live[subs[sid]][msg.header.seq] = plain(msg)
        except websockets.ConnectionClosed:
            pass
    # The server closed: the run is over. Its log, read by the mcap reader and the same
    # independent decoder.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory as F

    for _ in range(300):
        with open(log, "rb") as f:
            data = f.read()
        if data.endswith(b"\x89MCAP0\r\n"):
            break
        time.sleep(0.1)
    logged = {t: {} for t in COMPARED}
    with open(log, "rb") as f:
        for schema, channel, message, decoded in make_reader(f, decoder_factories=[F()]).iter_decoded_messages(topics=list(COMPARED)):
            if decoded.header.seq in live.get(channel.topic, {}):
                logged[channel.topic][decoded.header.seq] = plain(decoded)
    matched, mismatched = {}, []
    for t in COMPARED:
        n = 0
        for seq, v in live.get(t, {}).items():
            if logged[t].get(seq) == v:
                n += 1
            elif len(mismatched) < 3:
                mismatched.append({"topic": t, "seq": seq, "live": v, "log": logged[t].get(seq)})
        matched[t] = n
    print(json.dumps({
        "server": info.get("name"),
        "schemas": {t: list(s) for t, s in schemas.items()},
        "received": {t: len(v) for t, v in live.items()},
        "seq_range": {t: [min(v), max(v)] if v else None for t, v in live.items()},
        "min_seq_step": {t: min(b - a for a, b in zip(sorted(v), sorted(v)[1:])) if len(v) > 1 else None for t, v in live.items()},
        "matched": matched,
        "mismatched": mismatched,
    }))


async def stall(url):
    # max_queue=1: the library stops reading the socket once one message waits, so
    # the server's writes back up into its own per-client queue.
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, max_queue=1) as ws:
        _info, channels = await handshake(ws)
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i + 1, "channelId": cid} for i, cid in enumerate(channels)]}))
        # Asleep until told (the flight has ended), reading nothing meanwhile.
        await asyncio.get_running_loop().run_in_executor(None, sys.stdin.readline)
        received, closed = 0, "no"
        try:
            while True:
                m = await asyncio.wait_for(ws.recv(), timeout=20.0)
                received += isinstance(m, bytes)
        except websockets.ConnectionClosed:
            closed = "yes"
        except asyncio.TimeoutError:
            closed = "timeout"
    print(json.dumps({"received": received, "closed": closed, "channels": len(channels)}))


async def garbage(url):
    out = {}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS) as ws:
        await handshake(ws)
        await ws.send("{this is not json")
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": "nope"}))
        replies = []
        try:
            while len(replies) < 2:
                m = await asyncio.wait_for(ws.recv(), timeout=2.0)
                if isinstance(m, str):
                    replies.append(json.loads(m))
            out["first_client"] = "answered"
        except asyncio.TimeoutError:
            out["first_client"] = "silent"
        except websockets.ConnectionClosed:
            out["first_client"] = "dropped"
        out["replies"] = [r.get("op") + ":" + str(r.get("level", "")) for r in replies]
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS) as ws:
        info, channels = await handshake(ws)
        out["second_client"] = {"server": info.get("name"), "channels": len(channels)}
    print(json.dumps(out))


if __name__ == "__main__":
    cmd, url = sys.argv[1], sys.argv[2]
    if cmd == "check":
        asyncio.run(check(url, sys.argv[3]))
    elif cmd == "stall":
        asyncio.run(stall(url))
    elif cmd == "garbage":
        asyncio.run(garbage(url))
    else:
        sys.exit(f"unknown command {cmd}")
