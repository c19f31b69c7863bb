#!/usr/bin/python3
"""The fleet of deploy/local-fleet.sh: 3 replicas behind HAProxy on one store folder.

  fleet_test.py SKYBRICK LOCAL_FLEET DATA_DIR load      mixed load for 20 s, a replica SIGKILLed and
                                                        restarted: no failed or cut answer, answers
                                                        identical to one server's, decodes <= 1.5x
                                                        one server's
  fleet_test.py SKYBRICK LOCAL_FLEET DATA_DIR reingest  a cube re-ingested with --force under the
                                                        fleet: every replica serves the new version
                                                        within 5 s (exit 77 = skipped when `serve`
                                                        has no --rescan)
Exit 0 on success, 1 with a line per failure, 77 when skipped.
"""
import hashlib
import os
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

from fleet_common import free_port, mixed_requests, run_fleet, run_ingest

SKYBRICK, FLEET, DATA, MODE = sys.argv[1:5]
failures = []


def check(ok, what):
    if not ok:
        failures.append(what)
        print("FAIL:", what, flush=True)


CUT = -1  # status of an answer whose headers came but whose body was cut short


def get(port, path, timeout=60):
    """(status, body) of GET http://127.0.0.1:port/path; status 0 when no answer came (refused,
    reset, timed out), CUT when the headers came and the body was cut short."""
    try:
        r = urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=timeout)
    except urllib.error.HTTPError as e:
        return e.code, e.read()
    except Exception as e:
        return 0, str(e).encode()
    with r:
        try:
            return r.status, r.read()
        except Exception as e:  # http.client.IncompleteRead, a reset while reading the body
            return CUT, str(e).encode()


def metric(port, name):
    status, body = get(port, "/metrics")
    if status != 200:
        return None
    m = re.search(rb"^" + name.encode() + rb" (\d+)", body, re.M)
    return int(m.group(1)) if m else 0


def start_server(stores, log):
    """A standalone `skybrick serve` on a free port; returns (process, port)."""
    f = open(log, "w")
    p = subprocess.Popen([SKYBRICK, "serve", stores, "--bind", "127.0.0.1", "--port", "0", "-q"],
                         stderr=f, stdout=f, stdin=subprocess.DEVNULL)
    for _ in range(400):
        m = re.search(r"on http://127\.0\.0\.1:(\d+)/", open(log).read())
        if m:
            return p, int(m.group(1))
        if p.poll() is not None:
            raise SystemExit("reference server exited: " + open(log).read())
        time.sleep(0.05)
    raise SystemExit("reference server did not start")


def fleet(*args):
    run_fleet(FLEET, *args)


def ingest(src, out, *extra):
    run_ingest(SKYBRICK, src, out, *extra)


def load_test(tmp):
    stores = os.path.join(tmp, "stores")
    os.makedirs(stores)
    # Small bricks, so the requests touch a few hundred of them.
    ingest(os.path.join(DATA, "l1448_13co.fits"), os.path.join(stores, "l1448.skyb"), "--brick", "16", "--shard", "64")
    ingest(os.path.join(DATA, "NGC6503_fv_datacube.fit"), os.path.join(stores, "ngc6503.skyb"), "--brick", "16", "--shard", "64")
    reqs = mixed_requests()

    # One server: the reference answers, and the bricks it decodes for one pass of the requests.
    ref, ref_port = start_server(stores, os.path.join(tmp, "ref.log"))
    try:
        expected = {}
        for r in reqs:
            status, body = get(ref_port, r)
            if status != 200:
                raise SystemExit(f"reference server answered {status} to {r}: {body[:200]!r}")
            expected[r] = hashlib.sha256(body).hexdigest()
        one_server = metric(ref_port, "skybrick_bricks_decoded_total")
    finally:
        ref.terminate()
        ref.wait(10)
    check(one_server > 0, "the reference server decoded no brick: the decode comparison is empty")

    run = os.path.join(tmp, "fleet")
    port = free_port()
    fleet("start", stores, "--replicas", "3", "--port", str(port), "--run-dir", run, "--bin", SKYBRICK)
    replica_ports = [int(open(os.path.join(run, f"replica-{i}.port")).read()) for i in (1, 2, 3)]
    victim = 1
    try:
        # The same pass through the balancer: routed by cube, the replicas together decode about
        # what one server does.
        for r in reqs:
            status, body = get(port, r)
            check(status == 200 and hashlib.sha256(body).hexdigest() == expected[r],
                  f"first pass: {r} answered {status}, {'same' if hashlib.sha256(body).hexdigest() == expected[r] else 'different'} body")
        decoded = [metric(p, "skybrick_bricks_decoded_total") for p in replica_ports]
        print(f"bricks decoded: one server {one_server}, replicas {decoded} (sum {sum(decoded)})", flush=True)
        check(sum(decoded) <= 1.5 * one_server,
              f"the replicas decoded {sum(decoded)} bricks, more than 1.5x one server's {one_server}")

        # 20 s of mixed load from 4 clients; the busiest replica is SIGKILLed at 5 s and restarted
        # at 10 s.
        victim = max(range(3), key=lambda i: decoded[i]) + 1
        stop_at = time.monotonic() + 20
        counts = {"ok": 0, "failed": 0, "cut": 0}
        lock = threading.Lock()
        killed_at = [None]

        def client(seed):
            rng = random.Random(seed)
            while time.monotonic() < stop_at:
                r = rng.choice(reqs)
                started = time.monotonic()
                status, body = get(port, r)
                good = status == 200 and hashlib.sha256(body).hexdigest() == expected[r]
                # Cut: the headers came, the body was cut short (what a balancer cannot retry: the
                # replica writes each answer as one unit so that a kill leaves none half-sent).
                cut = status == CUT
                with lock:
                    counts["ok" if good else "cut" if cut else "failed"] += 1
                    if not good and counts["failed"] + counts["cut"] <= 8:
                        when = "" if killed_at[0] is None else f", started {started - killed_at[0]:+.3f} s from the kill"
                        print(f"{'cut answer' if cut else 'failed answer'}: {r} -> {status}{when} {body[:120]!r}",
                              flush=True)

        threads = [threading.Thread(target=client, args=(s,)) for s in range(4)]
        for t in threads:
            t.start()
        time.sleep(5)
        pid = int(open(os.path.join(run, f"replica-{victim}.pid")).read())
        killed_at[0] = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        print(f"killed replica {victim} (pid {pid}) at 5 s", flush=True)
        time.sleep(5)
        fleet("restart", str(victim), "--run-dir", run)
        print(f"restarted replica {victim} at {20 - (stop_at - time.monotonic()):.1f} s", flush=True)
        for t in threads:
            t.join()
        # What the balancer retried (it logs only sessions with a retry, an error or a 5xx).
        log = open(os.path.join(run, "balancer.log"), errors="replace").read()
        retried = len(re.findall(r" [A-Za-z-]{4} \d+/\d+/\d+/\d+/\+?[1-9]\d* ", log))
        print(f"load: {counts['ok']} good answers, {counts['failed']} failed, {counts['cut']} cut after "
              f"their headers; the balancer retried {retried} requests", flush=True)
        check(counts["failed"] == 0, f"{counts['failed']} failed or different answers under load")
        check(counts["cut"] == 0, f"{counts['cut']} answers cut after their headers")
        check(counts["ok"] >= 100, f"only {counts['ok']} answers in 20 s")
        # The restarted replica rejoined: the balancer sent it requests again.
        served = get(replica_ports[victim - 1], "/metrics")[1]
        split = [metric(p, "skybrick_answers_split_total") for p in replica_ports]
        print(f"answers the kernel took in more than one call, per replica: {split}", flush=True)
        rejoined = sum(int(n) for n in re.findall(rb'^skybrick_requests_total\{route="/api/v1/cubes/\{id\}/[^"]*",status="200"\} (\d+)', served, re.M))
        check(rejoined > 0, f"the restarted replica {victim} served no cube request after rejoining")
    finally:
        if failures:
            for name in ("balancer.log", f"replica-{victim}.log"):
                print(f"--- {name}:", open(os.path.join(run, name), errors="replace").read()[-1500:])
        fleet("stop", "--run-dir", run)


def write_raw(path, value, dims=(24, 20, 18)):
    n = dims[0] * dims[1] * dims[2]
    with open(path, "wb") as f:
        f.write(struct.pack(f"<{n}f", *([value] * n)))


def reingest_test(tmp):
    help_text = subprocess.run([SKYBRICK, "serve", "--help"], capture_output=True, text=True).stdout
    if "--rescan" not in help_text:
        print("SKIP: this skybrick serve has no --rescan (issue 14's store re-scan is not in this build)")
        sys.exit(77)
    stores = os.path.join(tmp, "stores")
    os.makedirs(stores)
    raw = os.path.join(tmp, "c.raw")
    write_raw(raw, 1.5)
    out = os.path.join(stores, "fresh.skyb")
    ingest(raw, out, "--dims", "24,20,18")
    run = os.path.join(tmp, "fleet")
    port = free_port()
    fleet("start", stores, "--replicas", "3", "--port", str(port), "--run-dir", run, "--bin", SKYBRICK,
          "--", "--rescan", "1")
    replica_ports = [int(open(os.path.join(run, f"replica-{i}.port")).read()) for i in (1, 2, 3)]
    path = "/api/v1/cubes/fresh/value?x=3&y=4&z=5"
    try:
        for p in replica_ports:
            status, body = get(p, path)
            check(status == 200 and b'"value":1.5' in body, f"replica on {p} before: {status} {body[:100]!r}")
        write_raw(raw, 2.5)
        ingest(raw, out, "--dims", "24,20,18", "--force")
        t0 = time.monotonic()
        pending = set(replica_ports)
        while pending and time.monotonic() - t0 < 5:
            for p in list(pending):
                status, body = get(p, path, timeout=5)
                if status == 200 and b'"value":2.5' in body:
                    pending.discard(p)
            time.sleep(0.05)
        print(f"new version on every replica after {time.monotonic() - t0:.2f} s" if not pending else
              f"replicas {sorted(pending)} still serve the old version after 5 s", flush=True)
        check(not pending, f"replicas on ports {sorted(pending)} did not serve the new version within 5 s")
        status, body = get(port, path)
        check(status == 200 and b'"value":2.5' in body, f"the balancer answers {status} {body[:100]!r}")
    finally:
        fleet("stop", "--run-dir", run)


tmp = tempfile.mkdtemp(prefix="skybrick-fleet-")
try:
    {"load": load_test, "reingest": reingest_test}[MODE](tmp)
finally:
    shutil.rmtree(tmp, ignore_errors=True)
if failures:
    sys.exit(1)
print("OK")
