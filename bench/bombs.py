"""Decompression bombs against ``POST /v1/maps``: what a PNG declaring 7990 x 7990 RGBA pixels
(62 M, under Pillow's 89 M warning and the core's 64 M limit, over the service's 16 M
``max_map_cells``; ~250 KB of zlib) costs the service, against the peer that decodes it in full
before the cell check (what the service did before issue 26: Pillow's ``load`` and the RGBA
conversion, then the 413).

Rows: the service (``fusionnav serve`` in a child process, store in memory) answering one bomb
and four in parallel, with its peak resident memory (``VmHWM``) over what it held before; the
peer (a child process decoding the same bytes as the old decoder did). Targets (issue 26): 413
within 50 ms and < 50 MB for one bomb, < 200 MB for four in parallel.

``python -m bench bombs``. Times on a loaded machine are noisy; the memory figures are not.
"""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from tempfile import TemporaryDirectory

import httpx

from link.config import free_tcp_port

from . import processes
from .targets import Targets

SIDE = 7990
MIB = 1024 * 1024
PEER = """
import io, sys
from pathlib import Path
from PIL import Image
def status(field):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
data = sys.stdin.buffer.read()
Path("/proc/self/clear_refs").write_text("5")
before = status("VmRSS")
img = Image.open(io.BytesIO(data))
img.load()
img = img.convert("RGBA")
print(status("VmHWM") - before)
"""


def png_bomb(side: int = SIDE) -> bytes:
    """A valid PNG of ``side x side`` transparent black RGBA pixels, compressed to ~4 KB per
    megapixel (filter byte 0 and zero pixels on every row)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    row = bytes(1 + 4 * side)
    packer = zlib.compressobj(9)
    body = b"".join(packer.compress(row) for _ in range(side)) + packer.flush()
    header = struct.pack(">IIBBBBB", side, side, 8, 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", body)
            + chunk(b"IEND", b""))


def _status(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no {field} in /proc/{pid}/status")


def reset_peak(pid: int) -> int:
    """Reset the peak resident memory of process ``pid`` to its current one (Linux
    ``clear_refs`` 5) and return that [bytes]."""
    Path(f"/proc/{pid}/clear_refs").write_text("5")
    return _status(pid, "VmRSS")


def peak_rss(pid: int) -> int:
    """Peak resident memory of process ``pid`` since :func:`reset_peak` [bytes] (``VmHWM``)."""
    return _status(pid, "VmHWM")


def _serve(port: int, data_dir: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "FUSIONNAV_STORE": "memory", "FUSIONNAV_DATA_DIR": str(data_dir),
           "FUSIONNAV_LOG_LEVEL": "warning", "FUSIONNAV_ZENOH_LISTEN": f"tcp/127.0.0.1:"
           f"{free_tcp_port()}", "FUSIONNAV_MAX_CONCURRENT_UPLOADS": "4"}
    return subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _post(http: httpx.Client, bomb: bytes) -> tuple[int, float]:
    started = time.perf_counter()
    response = http.post("/v1/maps", files={"file": ("bomb.png", io.BytesIO(bomb))})
    return response.status_code, time.perf_counter() - started


def measure_service(bomb: bytes) -> dict[str, float]:
    """A small valid PNG (the reference), one bomb, then four in parallel, against a fresh
    service: statuses, latencies [s] and peak memory over the ready service's [bytes]."""
    port = free_tcp_port()
    base = f"http://127.0.0.1:{port}"
    with TemporaryDirectory() as tmp:
        proc = _serve(port, Path(tmp))
        try:
            processes.await_up(
                proc, lambda: httpx.get(f"{base}/readyz", timeout=2).status_code == 200,
                "fusionnav serve did not become ready", poll=0.2)
            with httpx.Client(base_url=base, timeout=60) as http:
                _post(http, png_bomb(63))  # first request paths warm (imports, form parser)
                small_status, small = _post(http, png_bomb(64))
                before = reset_peak(proc.pid)
                status, one = _post(http, bomb)
                one_bytes = peak_rss(proc.pid) - before
                before = reset_peak(proc.pid)
                with ThreadPoolExecutor(4) as pool:
                    results = list(pool.map(lambda _: _post(http, bomb), range(4)))
                four_bytes = peak_rss(proc.pid) - before
        finally:
            proc.terminate()
            proc.wait(30)
    return {"small_status": small_status, "small_s": small, "status": status, "one_s": one,
            "one_bytes": one_bytes,
            "four_status": max(s for s, _ in results), "four_s": max(t for _, t in results),
            "four_bytes": four_bytes,
            "refused": sum(s == 413 for s in (status, *(s for s, _ in results)))}


def measure_peer(bomb: bytes) -> dict[str, float]:
    """The old path: a child process decodes the bomb in full (then the cell check would 413)."""
    started = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", PEER], input=bomb, capture_output=True,
                         check=True)
    return {"one_s": time.perf_counter() - started, "one_bytes": int(out.stdout)}


def main() -> int:
    bomb = png_bomb()
    print(f"PNG bomb: {SIDE}x{SIDE} RGBA = {SIDE * SIDE / 1e6:.1f} M pixels in "
          f"{len(bomb) / 1024:.0f} KB (the machine may be loaded: times are noisy)")
    service = measure_service(bomb)
    peer = measure_peer(bomb)
    print(f"{'row':44} {'status':>6} {'time':>9} {'peak memory':>12}")
    print(f"{'reference: a 64x64 PNG stored':44} {service['small_status']:>6} "
          f"{service['small_s'] * 1000:>7.1f}ms {'-':>12}")
    print(f"{'fusionnav serve, one bomb (header check)':44} {service['status']:>6} "
          f"{service['one_s'] * 1000:>7.1f}ms {service['one_bytes'] / MIB:>9.1f} MB")
    print(f"{'fusionnav serve, four bombs in parallel':44} {service['four_status']:>6} "
          f"{service['four_s'] * 1000:>7.1f}ms {service['four_bytes'] / MIB:>9.1f} MB")
    print(f"{'peer: full decode, then the cell check':44} {'-':>6} "
          f"{peer['one_s'] * 1000:>7.0f}ms {peer['one_bytes'] / MIB:>9.1f} MB")
    targets = Targets()
    targets.check("bombs answered 413 MAP_TOO_LARGE (of 5)", service["refused"], ">=", 5)
    targets.check("one bomb: time to the 413", service["one_s"] * 1000, "<=", 50, "ms")
    targets.check("one bomb: peak memory", service["one_bytes"] / MIB, "<", 50, "MB")
    targets.check("four bombs in parallel: peak memory", service["four_bytes"] / MIB, "<", 200,
                  "MB")
    return targets.report()


if __name__ == "__main__":
    sys.exit(main())
