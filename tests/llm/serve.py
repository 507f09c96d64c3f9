#!/usr/bin/env python3
"""Start a local llama.cpp HTTP server, for tests.

The server is llama.cpp's own C++ server (OpenAI-compatible: /v1/chat/completions,
/completion, /health, /v1/models, /tokenize, ...). It runs inside this process
through the prebuilt PyPI wheel ``xllamacpp`` (``pip install xllamacpp==2026.10.11549``).
See docs/llm-test-server.md for setup, the model, and the request and response formats.

Usage::

    python serve.py --model PATH --port N [--threads 1] [--ctx 2048]

How a harness talks to it:

* stdout gets exactly one line, ``READY http://127.0.0.1:N``, flushed, once
  ``GET /health`` answers ``200 {"status":"ok"}`` (the model is loaded) and
  ``GET /slots`` answers (the inference loop is running).
  Nothing else goes to stdout. llama.cpp's logs and this script's messages go to stderr.
  By default llama.cpp logs only errors (``--log-verbosity 1``), so a harness
  that pipes stderr and never reads it won't fill the pipe and stall the server.
  Use ``--log-verbosity 3`` to get per-request timings.
* ``--port 0`` picks a free port. The READY line shows the port it got.
* The process runs until SIGTERM or SIGINT arrives, or until its stdin closes
  (EOF). Then it stops the server and exits 0. So a harness that holds the
  child's stdin pipe can stop it by dropping the pipe, and the server also
  goes away if the harness dies. Pass ``--ignore-stdin`` when stdin is
  /dev/null or a terminal that you don't mean to close.
* If it fails before READY, it writes ``serve.py: error: ...`` to stderr and
  exits non-zero: 2 for a bad argument or a missing or unreadable model,
  3 if xllamacpp is not installed, 4 if the server failed to start (bad model
  file, port in use, ...), 5 if the server didn't become ready in
  ``--ready-timeout`` seconds. A stop request that comes in before READY
  still waits for readiness (see wait_ready) and then exits 0 without
  printing READY.
"""

import os

# Must be set before xllamacpp (and so libgomp) is loaded. Otherwise idle OpenMP
# worker threads spin and take up a core on a small machine.
os.environ["OMP_WAIT_POLICY"] = "passive"

import argparse
import json
import signal
import sys
import threading
import time
import urllib.error
import urllib.request

PROG = "serve.py"


def err(msg):
    print(f"{PROG}: {msg}", file=sys.stderr, flush=True)


def fail(code, msg):
    err(f"error: {msg}")
    sys.exit(code)


def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Serve a GGUF model with llama.cpp's HTTP server (via xllamacpp).",
    )
    ap.add_argument("--model", required=True, help="path to a .gguf model file")
    ap.add_argument("--port", required=True, type=int, help="TCP port (0 = pick a free one)")
    ap.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    ap.add_argument("--threads", type=int, default=1, help="CPU threads for generation and prompt processing (default 1)")
    ap.add_argument("--ctx", type=int, default=2048, help="context size in tokens (default 2048)")
    ap.add_argument("--parallel", type=int, default=1, help="number of server slots (default 1)")
    ap.add_argument("--ready-timeout", type=float, default=120.0, help="seconds to wait for readiness after the model loads (default 120)")
    ap.add_argument(
        "--log-verbosity", type=int, default=1,
        help="llama.cpp log threshold: 1 = errors only (default, ~0 bytes per good request), "
        "3 = info (about 1 KB of stderr per request), 0 = nearly silent",
    )
    ap.add_argument("--ignore-stdin", action="store_true", help="don't exit when stdin closes")
    args = ap.parse_args(argv)
    if not (0 <= args.port <= 65535):
        fail(2, f"--port must be in 0..65535, got {args.port}")
    if args.threads < 1:
        fail(2, f"--threads must be >= 1, got {args.threads}")
    if args.ctx < 16:
        fail(2, f"--ctx must be >= 16, got {args.ctx}")
    if args.parallel < 1:
        fail(2, f"--parallel must be >= 1, got {args.parallel}")
    return args


def check_model(path):
    if not os.path.exists(path):
        fail(2, f"model file not found: {path}")
    if not os.path.isfile(path):
        fail(2, f"model path is not a regular file: {path}")
    if not os.access(path, os.R_OK):
        fail(2, f"model file is not readable: {path}")
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"GGUF":
        fail(2, f"not a GGUF file (magic {magic!r}): {path}")


def wait_ready(base, timeout):
    """Wait until the server really serves. Return None when it does, or a reason.

    Two checks:
    1. GET /health answers 200 {"status":"ok"}, which means the model is loaded.
    2. GET /slots answers 200. This request is a task that the server's main loop
       has to process, so it proves the loop is running. That matters for
       shutdown: ~Server calls terminate() and then joins the loop thread.
       In xllamacpp 2026.10.11549, xlc.Server() returns just before the loop
       starts. A terminate() in that window is lost (start_loop sets running=true
       again), and the join hangs forever. Nothing may delete the server until
       this check has passed.
    """
    deadline = time.monotonic() + timeout
    last = None
    for path, ok in (("/health", lambda b: b.get("status") == "ok"), ("/slots", lambda b: True)):
        while True:
            if time.monotonic() >= deadline:
                return f"GET {path} not ok within {timeout:.0f}s (last: {last})"
            try:
                with urllib.request.urlopen(base + path, timeout=10) as r:
                    body = json.loads(r.read().decode("utf-8") or "null")
                    if r.status == 200 and ok(body if isinstance(body, dict) else {}):
                        break
                    last = f"HTTP {r.status} {str(body)[:200]}"
            except urllib.error.HTTPError as e:  # 503 while loading
                last = f"HTTP {e.code}"
            except (urllib.error.URLError, OSError, ValueError) as e:
                last = repr(e)
            time.sleep(0.05)
    return None


def shutdown(server_holder, code):
    """Stop the server (by dropping the last reference, which runs ~Server) and exit.

    A watchdog calls os._exit if the C++ shutdown hangs, so the process never
    outlives its harness.
    """
    def watchdog():
        time.sleep(30)
        err("shutdown took more than 30s; exiting hard")
        os._exit(code if code else 6)

    threading.Thread(target=watchdog, daemon=True, name="shutdown-watchdog").start()
    server_holder.clear()
    return code


def watch_stdin(stop):
    """Set `stop` once stdin reaches EOF (the parent closed the pipe or exited)."""
    try:
        fd = sys.stdin.fileno()
        while os.read(fd, 4096):
            pass  # anything written to stdin is ignored
    except (OSError, ValueError):
        pass
    stop.set()


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    check_model(args.model)

    stop = threading.Event()
    got = []

    def on_signal(signum, _frame):
        got.append(signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, on_signal)

    if not args.ignore_stdin:
        threading.Thread(target=watch_stdin, args=(stop,), daemon=True, name="stdin-watch").start()

    try:
        import xllamacpp as xlc
    except ImportError as e:
        fail(3, f"cannot import xllamacpp ({e}); install it with: pip install xllamacpp==2026.10.11549")

    p = xlc.CommonParams()
    p.model.path = os.path.abspath(args.model)
    p.n_ctx = args.ctx
    p.n_parallel = args.parallel
    p.cpuparams.n_threads = args.threads
    p.cpuparams_batch.n_threads = args.threads
    p.hostnames = [args.host]
    p.port = args.port
    p.endpoint_slots = True  # wait_ready() needs GET /slots
    p.verbosity = args.log_verbosity

    t0 = time.monotonic()
    try:
        # Loads the model and starts the HTTP server in background threads.
        # Blocks until the model is loaded. Raises RuntimeError on failure.
        server = [xlc.Server(p)]  # a list, so that shutdown() can drop the last reference
    except Exception as e:
        fail(4, f"server failed to start: {e} (llama.cpp's log above has details)")

    base = server[0].listening_address or f"http://{args.host}:{args.port}"
    # Run this even if a stop request has already come in (see wait_ready).
    why_not = wait_ready(base, args.ready_timeout)
    if why_not is not None:
        err(f"error: server not ready: {why_not}")
        # Deleting the server could hang here (see wait_ready), so don't.
        sys.stderr.flush()
        os._exit(5)
    if stop.is_set():
        err("stop requested before ready; shutting down")
        return shutdown(server, 0)

    err(f"ready in {time.monotonic() - t0:.2f}s at {base} (pid {os.getpid()})")
    try:
        sys.stdout.write(f"READY {base}\n")
        sys.stdout.flush()
    except BrokenPipeError:
        # Nobody reads stdout. Keep serving, and don't fail on the flush at exit.
        sys.stdout = open(os.devnull, "w")

    while not stop.wait(0.5):
        pass
    why = signal.Signals(got[0]).name if got else "stdin closed"
    err(f"shutting down ({why})")
    return shutdown(server, 0)


if __name__ == "__main__":
    sys.exit(main())
