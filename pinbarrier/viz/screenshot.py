"""Headless Chromium on a standalone replay: a screenshot, or the page's DOM at a given replay time."""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
from pathlib import Path

from ..errors import VizError

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL for a trusted local file, no GPU needed
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _replay_url(html: Path, time: float | None, gui: bool) -> str:
    frag = [] if gui else ["nogui"]
    if time is not None:
        frag.insert(0, f"t={time:g}")
    return html.as_uri() + ("#" + "&".join(frag) if frag else "")


def _run_chromium(
    html: str | Path,
    args: list[str],
    time: float | None,
    size: tuple[int, int],
    gui: bool,
    budget_ms: int,
    timeout: float,
) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium on the replay ``html`` with ``args``, on virtual time.

    ``--virtual-time-budget`` lets the page's scripts and rendering run to completion on virtual
    time, which suits a file with no network; a live server page needs a real-time wait instead.
    """
    exe = find_chromium()
    if exe is None:
        raise VizError("no chromium/google-chrome executable on PATH: install Debian's `chromium` package")
    html = Path(html).resolve()
    if not html.is_file():
        raise VizError(f"replay file not found: {html}")
    with tempfile.TemporaryDirectory(prefix="pinbarrier-chromium-") as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={int(budget_ms)}",
            f"--window-size={size[0]},{size[1]}",
            *args,
            _replay_url(html, time, gui),
        ]
        # its own session, so that a timeout stops chromium's helper processes too, not only the first one
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise VizError(f"chromium did not finish with {html} within {timeout:g} s") from exc
        out = subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)
    if out.returncode != 0:
        tail = "\n".join(out.stderr.splitlines()[-5:])
        raise VizError(f"chromium failed on {html} (exit code {out.returncode}): {tail}")
    return out


def screenshot(
    html: str | Path,
    png: str | Path,
    *,
    time: float | None = None,
    size: tuple[int, int] = (1280, 800),
    gui: bool = False,
    budget_ms: int = 10000,
    timeout: float = 180.0,
) -> Path:
    """Screenshot a standalone replay with headless Chromium, paused at ``time`` (s) when given."""
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    out = _run_chromium(html, [f"--screenshot={png}"], time, size, gui, budget_ms, timeout)
    if not png.is_file():
        tail = "\n".join(out.stderr.splitlines()[-5:])
        raise VizError(f"chromium wrote no screenshot of {html}: {tail}")
    return png


def dump_dom(
    html: str | Path,
    *,
    time: float | None = None,
    size: tuple[int, int] = (1280, 800),
    budget_ms: int = 10000,
    timeout: float = 180.0,
) -> str:
    """The replay's DOM (``--dump-dom``) once its scripts ran, paused at ``time`` (s) when given."""
    return _run_chromium(html, ["--dump-dom"], time, size, False, budget_ms, timeout).stdout
