#!/usr/bin/python3
"""Diagnostics for Fleet.load (not a ctest): the fleet of deploy/local-fleet.sh under the test's
mixed load, with a replica SIGKILLed and restarted again and again, and every answer a client did
not get whole classified.

  kill_loop.py SKYBRICK LOCAL_FLEET DATA_DIR [--seconds S] [--kills K] [--clients C] [--big]

Runs S seconds (default 40) of load from C clients (default 4) with K kills (default 8) spread over
it, each 1 s after the previous replica came back, rotating over the 3 replicas. --big adds
roi answers of 0.2-4 MB to the mix (the size bound of an answer a kill cannot cut).
Prints one line per answer that was not whole: the route kind, its expected size, what the client
got (status, bytes), how long after the nearest kill it started; then the balancer's log lines
for abnormal sessions (HAProxy termination states: SH = the server closed before the headers,
SD = during the body; the retries column). Last line: JSON counts.
"""
import argparse
import hashlib
import http.client
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from fleet_common import free_port, mixed_requests, run_fleet, run_ingest

ap = argparse.ArgumentParser()
ap.add_argument("skybrick")
ap.add_argument("fleet")
ap.add_argument("data")
ap.add_argument("--seconds", type=float, default=40)
ap.add_argument("--kills", type=int, default=8)
ap.add_argument("--clients", type=int, default=4)
ap.add_argument("--big", action="store_true")
ap.add_argument("--keep", action="store_true", help="keep the run folder (printed)")
a = ap.parse_args()


def get(port, path, timeout=60):
    """(status, body, whole): whole is False when the body was shorter than Content-Length or the
    connection failed; status 0 when no status line came."""
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        c.request("GET", path)
        r = c.getresponse()
    except Exception as e:
        c.close()
        return 0, str(e).encode(), False
    got = bytearray()
    try:
        while True:
            chunk = r.read(65536)
            if not chunk:
                break
            got += chunk
        whole = r.length in (None, 0)
    except http.client.IncompleteRead as e:
        got += e.partial
        whole = False
    except Exception:
        whole = False
    c.close()
    return r.status, bytes(got), whole


def ingest(src, out, *extra):
    run_ingest(a.skybrick, src, out, *extra)


def fleet(*args):
    run_fleet(a.fleet, *args)


def kind(path):
    m = re.search(r"/cubes/[^/]+/([a-z]+)(?:/[a-z])?", path)
    k = m.group(1) if m else path
    if k == "roi":
        m = re.search(r"budget=([0-9A-Z]+)", path)
        k += f"({m.group(1)})" if m else "(box)"
    return k


tmp = tempfile.mkdtemp(prefix="skybrick-killloop-")
run = os.path.join(tmp, "fleet")
try:
    stores = os.path.join(tmp, "stores")
    os.makedirs(stores)
    ingest(os.path.join(a.data, "l1448_13co.fits"), os.path.join(stores, "l1448.skyb"), "--brick", "16", "--shard", "64")
    ingest(os.path.join(a.data, "NGC6503_fv_datacube.fit"), os.path.join(stores, "ngc6503.skyb"), "--brick", "16", "--shard", "64")
    reqs = mixed_requests(a.big)
    port = free_port()
    fleet("start", stores, "--replicas", "3", "--port", str(port), "--run-dir", run, "--bin", a.skybrick)
    expected = {}
    for r in reqs:
        status, body, whole = get(port, r)
        if status != 200 or not whole:
            raise SystemExit(f"{r} answered {status} before any kill")
        expected[r] = (hashlib.sha256(body).hexdigest(), len(body))

    stop_at = time.monotonic() + a.seconds
    kills = []  # monotonic times
    lock = threading.Lock()
    counts = {"ok": 0, "status0": 0, "cut": 0, "bad_status": 0, "different": 0}
    bad = []

    def client(seed):
        rng = random.Random(seed)
        while time.monotonic() < stop_at:
            r = rng.choice(reqs)
            t0 = time.monotonic()
            status, body, whole = get(port, r)
            t1 = time.monotonic()
            if status == 200 and whole and hashlib.sha256(body).hexdigest() == expected[r][0]:
                key = "ok"
            elif status == 0:
                key = "status0"
            elif status == 200 and not whole:
                key = "cut"
            elif status != 200:
                key = "bad_status"
            else:
                key = "different"
            with lock:
                counts[key] += 1
                if key != "ok":
                    bad.append((key, r, status, len(body), t0, t1, body[:100] if status != 200 else b""))

    threads = [threading.Thread(target=client, args=(s,)) for s in range(a.clients)]
    for t in threads:
        t.start()
    gap = a.seconds / (a.kills + 1)
    for k in range(a.kills):
        time.sleep(max(0.0, gap - 1.0) if k else gap)
        if time.monotonic() > stop_at - 2:
            break  # the load is about to end: a kill now would cost nobody an answer
        victim = k % 3 + 1
        pid = int(open(os.path.join(run, f"replica-{victim}.pid")).read())
        with lock:
            kills.append(time.monotonic())
        os.kill(pid, signal.SIGKILL)
        time.sleep(1.0)
        fleet("restart", str(victim), "--run-dir", run)
    for t in threads:
        t.join()

    # What each replica saw (the restarted ones: since their restart).
    for i in (1, 2, 3):
        rp = int(open(os.path.join(run, f"replica-{i}.port")).read())
        st, text, _ = get(rp, "/metrics", timeout=10)
        vals = {}
        for name in ("skybrick_connections_accepted_total", "skybrick_connections_refused_total",
                     "skybrick_connections_open", "skybrick_answers_written_total", "skybrick_answers_split_total"):
            m = re.search(rb"^" + name.encode() + rb" (\d+)", text, re.M)
            vals[name.replace("skybrick_", "")] = int(m.group(1)) if m else None
        print(f"replica {i}: {vals}", flush=True)
    for key, r, status, n, t0, t1, head in bad:
        near = min(kills, key=lambda k: abs(k - t0)) if kills else t0
        print(f"{key}: {kind(r)} expected {expected[r][1]} B, got status {status} and {n} B; "
              f"started {t0 - near:+.3f} s from a kill, took {t1 - t0:.3f} s {head!r}", flush=True)
    log = open(os.path.join(run, "balancer.log"), errors="replace").read().splitlines()
    # With option dontlog-normal the balancer logs only sessions with an error, a retry or a 5xx.
    abnormal = [l for l in log if re.search(r" [A-Za-z-]{4} \d+/\d+/\d+/\d+/\+?\d+ ", l)]
    print(f"--- balancer: {len(abnormal)} abnormal sessions logged", flush=True)
    # Every session that ended in error; of those only retried and then answered, the count.
    for l in abnormal:
        if not re.search(r" 200 \d+ - - ---- ", l):
            print(l)
    states = {}
    for l in abnormal:
        m = re.search(r" (\d{3}|-1) \d+ - - ([A-Za-z-]{4}) \d+/\d+/\d+/\d+/(\+?)(\d+) ", l)
        if m:
            k = f"{m.group(1)} {m.group(2)} retries={m.group(4)}{' redispatched' if m.group(3) else ''}"
            states[k] = states.get(k, 0) + 1
    print(json.dumps({"counts": counts, "kills": len(kills), "balancer_states": states}), flush=True)
finally:
    subprocess.run([a.fleet, "stop", "--run-dir", run], capture_output=True)
    if a.keep:
        print("kept", tmp)
    else:
        shutil.rmtree(tmp, ignore_errors=True)
