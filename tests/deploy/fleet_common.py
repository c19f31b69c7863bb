"""What tests/deploy/fleet_test.py (ctest) and tests/deploy/kill_loop.py (diagnostics) share: a
free port, skybrick ingest and deploy/local-fleet.sh as one-line failures, and the mixed requests
of Fleet.load."""
import socket
import subprocess


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_fleet(fleet_sh, *args):
    r = subprocess.run([fleet_sh, *args], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise SystemExit(f"local-fleet.sh {' '.join(args)} failed: {r.stderr.strip()}")


def run_ingest(skybrick, src, out, *extra):
    r = subprocess.run([skybrick, "ingest", src, out, "-q", *extra], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"ingest {src} failed: {r.stderr.strip()}")


def mixed_requests(big=False):
    """Cutouts, spectra, tiles and small renders of both sample cubes; with `big`, budgeted cutouts
    of 0.2-4 MB too."""
    reqs = []
    for cube, (nx, ny, nz) in (("l1448", (105, 105, 53)), ("ngc6503", (64, 64, 30))):
        base = f"/api/v1/cubes/{cube}"
        for i in range(6):
            x0, y0, z0 = (i * 13) % (nx - 20), (i * 7) % (ny - 20), (i * 5) % (nz - 10)
            reqs.append(f"{base}/roi?box={x0}:{x0 + 20},{y0}:{y0 + 20},{z0}:{z0 + 10}&level=0&format=f32")
            reqs.append(f"{base}/spectrum?x={x0 + 3}&y={y0 + 4}")
            reqs.append(f"{base}/tiles/z/{z0 + i}/0/0/0")
        reqs.append(f"{base}/roi?budget=64KB&format=f32")
        for eye in ("3,-1,1", "-2,2,1.5", "0.5,3,0.5"):
            reqs.append(f"{base}/render?width=96&height=64&mode=mip&eye={eye}")
        reqs.append(f"{base}/render?width=80&height=80&mode=composite")
        if big:
            for budget in ("256KB", "1MB", "2MB", "4MB"):
                reqs.append(f"{base}/roi?budget={budget}&format=f32")
    return reqs
