"""First paint of the demo's timeline page in headless chromium: when the page first paints, when
its facts (group emotion, frames, scenes) show, and when the chart is drawn. Each load in a fresh
browser context (nothing cached), against its own `groupmood serve --no-worker` on 127.0.0.1.

    python -m benchmarks.first_paint                          # this tree ("after")
    python -m benchmarks.first_paint --root /tmp/before       # another source tree, e.g. the branch point
    python -m benchmarks.first_paint --data groupmood-data    # a data folder whose demo is analysed

Without --data the demo is analysed first by the measured tree (a minute or two on a quiet machine)
into a temporary folder kept for the next run (its path is printed; pass it with --data). Every run
serves a copy of the data folder, which stays as it was.
Add --cpu-slowdown 4 to measure as on a robot's slower CPU (chromium's CPU throttling).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: records, from navigation start, when the facts and the chart first appear (runs before the page's scripts)
PROBE = """
window.__marks = {};
new MutationObserver(() => {
  const m = window.__marks, now = performance.now();
  const facts = document.getElementById("facts");
  if (m.facts === undefined && facts && facts.textContent.trim()) m.facts = now;
  if (m.chart === undefined && document.querySelector("#timeline .main-svg")) m.chart = now;
}).observe(document, { subtree: true, childList: true, characterData: true, attributes: true });
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def serve(root: Path, data: Path, *, worker: bool, demo: bool = False) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    cmd = [sys.executable, "-m", "app.cli", "serve", "--data", str(data), "--port", str(port)]
    cmd += ["--demo"] if demo else []
    cmd += [] if worker else ["--no-worker"]
    log = (data.parent / f"serve-{port}.log").open("wb")
    proc = subprocess.Popen(cmd, cwd=root, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "/api/v1/health", timeout=2):
                return proc, url
        except OSError:
            time.sleep(0.3)
    proc.kill()
    raise SystemExit(f"the server did not start; see {log.name}")


def demo_id(url: str) -> int | None:
    with urllib.request.urlopen(url + "/api/v1/recordings?limit=5", timeout=10) as r:
        rows = json.loads(r.read())["data"]
    done = [row["id"] for row in rows if row["status"] == "done"]
    return done[0] if done else None


def analysed_demo(root: Path) -> Path:
    """A data folder with the demo analysed by the worker of the tree ``root`` (its own migrations)."""
    data = Path(tempfile.mkdtemp(prefix="groupmood-first-paint-")) / "data"
    data.mkdir()
    proc, url = serve(root, data, worker=True, demo=True)
    try:
        deadline = time.monotonic() + 900
        while demo_id(url) is None:
            if time.monotonic() > deadline:
                raise SystemExit("the demo was not analysed within 15 minutes")
            time.sleep(2)
    finally:
        proc.terminate()
        proc.wait(60)
    print(f"demo analysed into {data} (pass --data {data} next time)", file=sys.stderr)
    return data


def measure(url: str, recording: int, runs: int, slowdown: float) -> list[dict[str, float]]:
    from playwright.sync_api import sync_playwright

    out = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"])
        for _ in range(runs + 1):  # the first load warms the server (plotly compressed once, SQLite pages read)
            context = browser.new_context(viewport={"width": 1366, "height": 900})
            context.add_init_script(PROBE)
            page = context.new_page()
            cdp = context.new_cdp_session(page)
            cdp.send("Performance.enable")  # the renderer main thread's task time (TaskDuration)
            if slowdown > 1:
                cdp.send("Emulation.setCPUThrottlingRate", {"rate": slowdown})
            page.goto(f"{url}/recordings/{recording}", wait_until="commit")
            deadline = time.monotonic() + 120  # polled from here: the page's CSP forbids wait_for_function's eval
            while not page.evaluate("window.__marks && window.__marks.chart !== undefined"):
                if time.monotonic() > deadline:
                    raise SystemExit("the chart was not drawn within 2 minutes")
                time.sleep(0.05)
            paint = page.evaluate(
                "performance.getEntriesByType('paint').find(e => e.name === 'first-contentful-paint')?.startTime"
            )
            marks = page.evaluate("window.__marks")
            sent = page.evaluate(
                "performance.getEntriesByType('resource').filter(e => e.name.includes('plotly'))"
                ".map(e => e.transferSize)[0] || 0"
            )
            metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
            out.append(
                {
                    "first_paint_ms": paint,
                    "facts_ms": marks["facts"],
                    "chart_ms": marks["chart"],
                    "plotly_bytes": sent,
                    "main_thread_task_ms": 1000 * metrics.get("TaskDuration", 0.0),
                    "script_cpu_ms": 1000 * metrics.get("ScriptDuration", 0.0),
                }
            )
            context.close()
        browser.close()
    return out[1:]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=ROOT, help="source tree to serve (default: this one)")
    parser.add_argument("--data", type=Path, help="data folder with the demo analysed (default: analyse it now)")
    parser.add_argument("--runs", type=int, default=5, help="page loads measured (default 5)")
    parser.add_argument("--cpu-slowdown", type=float, default=1.0, help="chromium CPU throttling factor (default 1)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    data = args.data or analysed_demo(args.root)
    copy = Path(tempfile.mkdtemp(prefix="groupmood-first-paint-run-")) / "data"
    shutil.copytree(data, copy)
    proc, url = serve(args.root, copy, worker=False)
    try:
        recording = demo_id(url)
        if recording is None:
            raise SystemExit(f"{data} holds no analysed recording")
        rows = measure(url, recording, args.runs, args.cpu_slowdown)
    finally:
        proc.terminate()
        proc.wait(60)
        shutil.rmtree(copy.parent, ignore_errors=True)
    summary = {
        key: round(statistics.median(r[key] for r in rows), 1)
        for key in ("first_paint_ms", "facts_ms", "chart_ms", "plotly_bytes", "main_thread_task_ms", "script_cpu_ms")
    }
    summary.update(root=str(args.root), runs=args.runs, cpu_slowdown=args.cpu_slowdown, load=os.getloadavg()[0])
    print(f"{'run':>4} {'first paint':>12} {'facts':>8} {'chart':>8} {'plotly sent':>12} {'main-thread tasks':>16}")
    for i, r in enumerate(rows, 1):
        print(
            f"{i:>4} {r['first_paint_ms']:>10.0f}ms {r['facts_ms']:>6.0f}ms {r['chart_ms']:>6.0f}ms "
            f"{r['plotly_bytes'] / 1e6:>10.2f}MB {r['main_thread_task_ms']:>14.0f}ms"
        )
    print(
        f"median: first paint {summary['first_paint_ms']:.0f} ms, facts {summary['facts_ms']:.0f} ms, "
        f"chart {summary['chart_ms']:.0f} ms, renderer main-thread tasks {summary['main_thread_task_ms']:.0f} ms "
        f"(load average {summary['load']:.1f})"
    )
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "runs": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
