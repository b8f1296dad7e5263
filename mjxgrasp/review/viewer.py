"""Opening a recording: the native rerun viewer, or rerun's web viewer served to a browser; a
replayed trial in MuJoCo's viewer.

Both run the rerun binary of the installed rerun-sdk (``python -m rerun``), so they work without
the virtual environment on ``PATH``. :func:`serve_web` starts ``rerun --serve-web`` on a recording:
an HTTP server for the web viewer (``web_port``) and a gRPC server that streams the recording to
it (``grpc_port``), both on every interface. A browser on another machine opens
:func:`web_url` with this machine's host name, or, through ``ssh -L <web>:localhost:<web> -L
<grpc>:localhost:<grpc> host``, with ``localhost``. The viewer draws with WebGPU or WebGL; in a
browser without a GPU it falls back to a software rasteriser (slower, but it draws).

:func:`play_trial` shows a recorded trial (:class:`mjxgrasp.trials.trace.TrialTrace`) in MuJoCo's
own viewer (``mujoco.viewer.launch_passive``, which needs a display): the trial model's joint
positions of each snapshot, in simulated time.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from .._checks import fail

__all__ = ["WEB_PORT", "GRPC_PORT", "has_display", "open_viewer", "play_trial", "serve_web", "stop_server",
           "wait_for_port", "web_url"]

#: rerun's default ports: the web viewer's HTTP server and the gRPC server that streams the data.
WEB_PORT, GRPC_PORT = 9090, 9876


def _rerun_command(*args) -> list[str]:
    return [sys.executable, "-m", "rerun", *map(str, args)]


def open_viewer(path) -> int:
    """Open ``path`` (a .rrd) in the native rerun viewer and wait for it to close; its exit status."""
    return subprocess.run(_rerun_command(path), check=False).returncode


def _listening(port: int) -> bool:
    """Whether something accepts connections on ``port`` of this machine."""
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _check_port(name: str, port) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        fail(name, "a TCP port from 1 to 65535", repr(port))
    return port


def web_url(host: str = "localhost", web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> str:
    """The address a browser opens to see what :func:`serve_web` serves."""
    return f"http://{host}:{web_port}/?url={quote(f'rerun+http://{host}:{grpc_port}/proxy', safe='')}"


def serve_web(path, *, web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT, log=None) -> subprocess.Popen:
    """Start serving ``path`` (a .rrd) to web viewers; returns the server process, the leader of a
    process group of its own (``python -m rerun`` runs the rerun binary as its child): stop it with
    :func:`stop_server`. Raises a ValueError naming the port that is taken."""
    web_port, grpc_port = _check_port("web_port", web_port), _check_port("grpc_port", grpc_port)
    if web_port == grpc_port:
        fail("grpc_port", f"a port other than the web viewer's ({web_port})", repr(grpc_port))
    for name, port in (("web_port", web_port), ("grpc_port", grpc_port)):
        if _listening(port):
            fail(name, "a free TCP port", f"{port}, which another program listens on")
    return subprocess.Popen(_rerun_command("--serve-web", "--web-viewer-port", web_port, "--port", grpc_port,
                                           Path(path)),
                            stdout=log or subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)


def stop_server(process: subprocess.Popen, timeout: float = 10.0) -> None:
    """Stop a server of :func:`serve_web` and every process of its group (SIGTERM, then SIGKILL
    after ``timeout`` seconds)."""
    import os
    import signal

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            break
        try:
            process.wait(timeout)
            break
        except subprocess.TimeoutExpired:
            continue


def wait_for_port(port: int, timeout: float = 30.0, process: subprocess.Popen | None = None) -> None:
    """Wait until something listens on ``port`` of this machine; a RuntimeError after ``timeout``
    seconds, or as soon as ``process`` (the server) has exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _listening(port):
            return
        if process is not None and process.poll() is not None:
            raise RuntimeError(f"the rerun server exited with status {process.returncode} before port {port} opened")
        time.sleep(0.1)
    raise RuntimeError(f"nothing listened on port {port} within {timeout:.0f} s")


def has_display() -> bool:
    """Whether a window can be opened here: X11 or Wayland on Linux (``DISPLAY`` or
    ``WAYLAND_DISPLAY`` set); always on macOS and Windows."""
    import os

    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def play_trial(scene, gripper, trace, *, speed: float = 1.0, launch=None, keep_open: bool = True) -> int:
    """Play ``trace`` (a trial of ``scene`` with ``gripper``) in MuJoCo's viewer: each snapshot's joint
    positions (``trace.qpos``) forwarded through the trial model, ``speed`` times real time; then,
    with ``keep_open``, wait until the window is closed. ``launch``: ``mujoco.viewer.launch_passive``
    by default (any callable ``(model, data) -> handle`` with ``sync()``, ``is_running()`` and
    ``close()``). Returns the snapshots shown (fewer where the window was closed early)."""
    import mujoco

    from .._checks import positive_number
    from ..trials.model import trial_model

    speed = positive_number("speed", speed)
    model, _ = trial_model(scene, gripper)
    if trace.qpos.shape[1:] != (model.nq,):
        fail("trace", f"a trace of this scene and gripper (trial model with nq = {model.nq})",
             f"joint positions of width {trace.qpos.shape[1:]}")
    if launch is None:
        import mujoco.viewer

        launch = mujoco.viewer.launch_passive
    data = mujoco.MjData(model)
    handle = launch(model, data)
    shown, start = 0, time.monotonic()
    try:
        for k in range(len(trace)):
            if not handle.is_running():
                break
            data.qpos[:] = trace.qpos[k]
            data.time = trace.time[k] + model.opt.timestep
            mujoco.mj_forward(model, data)
            handle.sync()
            shown += 1
            time.sleep(max(0.0, start + data.time / speed - time.monotonic()))
        while keep_open and handle.is_running():
            time.sleep(0.05)
    finally:
        handle.close()
        deadline = time.monotonic() + 5.0            # let the viewer's thread take its window down before
        while handle.is_running() and time.monotonic() < deadline:     # the caller (or the interpreter) goes on
            time.sleep(0.01)
    return shown
