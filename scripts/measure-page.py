#!/usr/bin/env python3
"""Measures a report page in headless Chromium, in real time.

    scripts/measure-page.py FOLDER/index.html [open|bench|bench-play] [LOADS]

`open` reports how long the page takes to open: from the start of the
navigation to the end of its load event (Navigation Timing), by which time
its script has sorted, filtered and drawn every table and plot, and the
`data-ready` mark of its body. For a page with a mission replay, `bench`
draws every frame twice and reports the second pass's per-frame
draw-and-rasterise times, and `bench-play` plays the whole mission at the
fastest speed as a viewer would and reports the intervals between animation
frames and the work of each frame drawn (docs/benchmarks.md). The page is
opened LOADS times (default 5), each in a fresh browser; one JSON line per
load.

Chromium is driven over the DevTools protocol on a pipe (`--remote-debugging-
pipe`: file descriptors 3 and 4, messages ended by NUL), so that the page
runs in real time (`--dump-dom --virtual-time-budget` would run it in
virtual time, where animation frames do not come). Python's standard library
only; `chromium` (Debian's package) or $CASTAWAY_CHROMIUM.
"""
import json
import os
import subprocess
import sys
import tempfile
import time


class Browser:
    def __init__(self, exe):
        self.profile = tempfile.TemporaryDirectory()
        to_chrome_r, self.to_chrome = os.pipe()
        self.from_chrome, from_chrome_w = os.pipe()
        # The child reads commands on fd 3 and writes replies on fd 4.
        def fds():
            # Through fresh descriptors first, so that 3 and 4 are free and
            # stay open across exec (pipes are close-on-exec by default).
            r, w = os.dup(to_chrome_r), os.dup(from_chrome_w)
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--window-size=1280,2000", f"--user-data-dir={self.profile.name}",
             "--remote-debugging-pipe", "about:blank"],
            preexec_fn=fds, pass_fds=(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            close_fds=False)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self.next_id = 0
        self.buffer = b""

    def call(self, method, params=None, session=None):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.to_chrome, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self.buffer:
                chunk = os.read(self.from_chrome, 1 << 16)
                if not chunk:
                    raise RuntimeError("chromium closed the pipe")
                self.buffer += chunk
            raw, self.buffer = self.buffer.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def close(self):
        try:
            self.call("Browser.close")
        except RuntimeError:
            pass
        self.proc.wait(timeout=30)
        self.profile.cleanup()


# The replay's result, once its bench element shows one.
BENCH_PROBE = ("(function(){var e=document.querySelector('.replay-bench');"
               "return e&&!e.hidden?e.textContent:'';})()")
# The page's open time, once its load event has ended.
OPEN_PROBE = ("(function(){var n=performance.getEntriesByType('navigation')[0];"
              "if(!n||!n.loadEventEnd||document.body.getAttribute('data-ready')!=='1')return '';"
              "return JSON.stringify({open_ms:n.loadEventEnd-n.startTime,"
              "dom_content_loaded_ms:n.domContentLoadedEventEnd-n.startTime,"
              "page_bytes:n.decodedBodySize,charts:document.querySelectorAll('[data-chart-ready]').length});})()")


def measure(exe, page, mode, timeout_s=180):
    b = Browser(exe)
    try:
        url = "file://" + os.path.abspath(page) + "#" + mode
        target = b.call("Target.createTarget", {"url": url})["targetId"]
        session = b.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        deadline = time.time() + timeout_s
        probe = OPEN_PROBE if mode == "open" else BENCH_PROBE
        while time.time() < deadline:
            r = b.call("Runtime.evaluate", {"expression": probe, "returnByValue": True}, session)
            text = r.get("result", {}).get("value", "")
            if text:
                return json.loads(text)
            time.sleep(0.5)
        raise RuntimeError(f"{page}#{mode}: no result within {timeout_s} s")
    finally:
        b.close()


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    page = sys.argv[1]
    mode = sys.argv[2] if len(sys.argv) > 2 else "open"
    if mode not in ("open", "bench", "bench-play"):
        sys.exit(__doc__)
    loads = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    exe = os.environ.get("CASTAWAY_CHROMIUM", "chromium")
    for _ in range(loads):
        print(json.dumps(measure(exe, page, mode)), flush=True)


if __name__ == "__main__":
    main()
