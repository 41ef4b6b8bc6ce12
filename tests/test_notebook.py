"""docs/quickstart.ipynb run by a real kernel, and the players in real notebook front ends.

- nbclient runs the notebook top to bottom with ipykernel: every cell succeeds and the players'
  outputs are there.
- The executed notebook exported to HTML by nbconvert, opened from disk in headless Chromium:
  every player draws, logs no error and asks nothing of a network (nbconvert's own template
  loads require.js and MathJax from a network: those requests come from the page, not from a
  player, and are aborted).
- A live Jupyter server (JupyterLab, Jupyter Notebook 7 and the classic notebook, nbclassic):
  a cell run in the browser shows the player, which draws the body.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from browser_support import (
    Browser,
    body_mask,
    player_frames,
    save_png,
    shots_dir,
    skeleton_mask,
    snapshot,
    wait_ready,
)
from conftest import ROOT, require_module

pytestmark = pytest.mark.slow

NOTEBOOK = ROOT / "docs" / "quickstart.ipynb"
#: the players of the quickstart, in order: the capture's skeleton, the retargeted body, the
#: trial (body and skeleton), the BVH read back and retargeted, the AMASS-layout file
PLAYERS = 5


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The quickstart notebook executed by ipykernel in a fresh folder: (notebook, folder)."""
    nbformat = require_module("nbformat", "pip install nbformat (the test extra)")
    nbclient = require_module("nbclient", "pip install nbclient (the test extra)")
    require_module("ipykernel", "pip install ipykernel (the test extra)")
    where = tmp_path_factory.mktemp("quickstart")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit it clean"
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(where)}})  # fmt: skip
    client.execute()
    nbformat.write(nb, where / "quickstart.ipynb")
    return nb, where


@pytest.fixture(scope="module")
def browser():
    """One Chromium for the module (the live test lets the local Jupyter server through)."""
    require_module("PIL", "comes with imageio (the render extra)")
    with Browser(1200, 900) as b:
        yield b


def _player_outputs(nb):
    found = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            text = out.get("data", {}).get("text/html", "")
            if 'class="smplmocap-player"' in text:
                found.append(text)
    return found


def test_every_cell_runs_and_plays(executed):
    nb, _ = executed
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.get("execution_count") for c in code)
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert errors == []
    players = _player_outputs(nb)
    assert len(players) == PLAYERS
    # the fidelity report and the files written are in the outputs too
    text = "".join(o.get("text", "") for c in code for o in c.outputs if o.output_type == "stream")
    assert "left_hip" in text and "walk.html" in text and "SMPL+H" in text


def test_exported_html_plays_offline(executed, browser):
    """nbconvert's HTML of the executed notebook, opened from disk: five players draw."""
    nbconvert = require_module("nbconvert", "pip install nbconvert (the test extra)")
    nb, where = executed
    body, _ = nbconvert.HTMLExporter().from_notebook_node(nb)
    page_path = where / "quickstart.html"
    page_path.write_text(body, encoding="utf-8")
    browser.log.clear()
    page = browser.page()
    page.goto(page_path.as_uri())
    frames = player_frames(page)
    assert len(frames) == PLAYERS
    for k, frame in enumerate(frames):
        wait_ready(frame)  # every player has drawn (a failed one says why in its HUD)
        if k > 1:  # the pictures of the capture alone and of the body are looked at
            continue
        frame.frame_element().scroll_into_view_if_needed()
        img = snapshot(frame)
        save_png(img, f"exported_notebook_player{k}.png")
        if k == 0:  # the capture alone: its skeleton, no body
            assert skeleton_mask(img).sum() > 200 and body_mask(img).sum() < 20
        else:
            assert body_mask(img).sum() > 500, k
    if shots_dir():
        page.screenshot(path=f"{shots_dir()}/exported_notebook.png")
    page.close()
    player_errors = [e for e in browser.log.errors if not e[0].startswith(("http:", "https:"))]
    assert player_errors == []
    # the template's own scripts are the only requests for a network, and none is a player's
    assert all(f == page_path.as_uri() for f, _ in browser.log.remote), browser.log.remote
    assert all("require" in u or "mathjax" in u.lower() for _, u in browser.log.remote)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def jupyter(tmp_path_factory):
    """A Jupyter server (JupyterLab, Notebook 7, nbclassic) on a free local port: (base URL, token,
    folder holding live.ipynb, a one-cell notebook that shows the bundled trial)."""
    for name in ("jupyterlab", "notebook", "nbclassic", "ipykernel"):
        require_module(name, f"pip install {name} (the test extra)")
    nbformat = require_module("nbformat")
    where = tmp_path_factory.mktemp("jupyter")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(
        "import smplmocap\nfrom smplmocap.pipeline import load_trial\n"
        "smplmocap.show(load_trial(), autoplay=False, skeleton=True)")]  # fmt: skip
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, where / "live.ipynb")
    port, token = _free_port(), "smplmocap-test"
    env = dict(os.environ)
    for key, sub in (("JUPYTER_CONFIG_DIR", "config"), ("JUPYTER_RUNTIME_DIR", "runtime"),
                     ("JUPYTERLAB_WORKSPACES_DIR", "workspaces")):  # fmt: skip
        env[key] = str(where / ".jupyter" / sub)
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--allow-root", "--ip=127.0.0.1",
           f"--port={port}", f"--ServerApp.token={token}", f"--ServerApp.root_dir={where}",
           "--LabApp.news_url=None",
           "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]  # fmt: skip
    log = open(where / "server.log", "wb")  # noqa: SIM115 (the server writes it until teardown)
    proc = subprocess.Popen(cmd, cwd=where, env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2):
                    break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    log.flush()
                    pytest.fail("jupyter server did not start: "
                                + (where / "server.log").read_text(errors="replace")[-2000:])  # fmt: skip
                time.sleep(0.5)
        yield base, token, where
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
        shutil.rmtree(where / ".jupyter", ignore_errors=True)


FRONT_ENDS = {
    "jupyterlab": ("lab/tree/live.ipynb", ".jp-Cell .cm-content"),
    "notebook7": ("notebooks/live.ipynb", ".jp-Cell .cm-content"),
    "nbclassic": ("nbclassic/notebooks/live.ipynb", ".CodeMirror"),
}


def test_live_front_ends(jupyter, browser):
    """In each front end, the cell run in the browser shows the player, which draws the body
    and the skeleton, with no error from the player and no request outside the machine."""
    base, token, _ = jupyter
    browser.log.clear()
    browser.allow = (*browser.allow, base)
    for name, (path, editor) in FRONT_ENDS.items():
        page = browser.page()
        page.goto(f"{base}/{path}?token={token}")
        page.wait_for_selector(editor, timeout=90_000)
        # a cell run before the kernel is up is queued; the pause lets the page settle
        page.wait_for_timeout(1500)
        from playwright.sync_api import TimeoutError as PageTimeout

        handle = None
        for _ in range(3):  # a key press the page was not ready for is lost: press again
            page.locator(editor).first.click()
            page.keyboard.press("Shift+Enter")
            try:
                handle = page.wait_for_selector("iframe.smplmocap-player", timeout=40_000)
                break
            except PageTimeout:
                if shots_dir():
                    page.screenshot(path=f"{shots_dir()}/live_{name}_waiting.png")
        assert handle is not None, f"{name}: the cell showed no player"
        frame = handle.content_frame()
        wait_ready(frame)
        img = snapshot(frame)
        save_png(img, f"live_{name}_player.png")
        if shots_dir():
            page.screenshot(path=f"{shots_dir()}/live_{name}.png")
        assert body_mask(img).sum() > 500, name
        assert skeleton_mask(img).sum() > 100, name
        frame.evaluate("window.smplmocapPlayer.setFrame(60)")
        assert frame.evaluate("window.smplmocapPlayer.frame()") == 60
        page.close()
    player_errors = [e for e in browser.log.errors if e[0].startswith(("about:srcdoc", "blob:"))]
    assert player_errors == []
    assert browser.log.remote == [], browser.log.remote
