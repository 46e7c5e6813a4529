"""Open an HTML page in headless Chromium and report its images and console errors (test helper)."""
from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: injected first into <head>: records console errors and failed loads, then on load writes
#: {images, broken, errors} into <pre id="page-check">
CHECK_SCRIPT = """<script>
window.__pageErrors = [];
(function () {
  var orig = console.error;
  console.error = function () {
    window.__pageErrors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    return orig.apply(console, arguments);
  };
  window.addEventListener("error", function (e) {
    var t = e.target;
    window.__pageErrors.push(t && t !== window ? "load error: " + (t.alt || t.tagName) : "error: " + e.message);
  }, true);
  window.addEventListener("load", function () {
    var imgs = Array.prototype.slice.call(document.images);
    var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                     .map(function (i) { return i.alt || "(no alt)"; });
    var out = document.createElement("pre");
    out.id = "page-check";
    out.textContent = JSON.stringify({images: imgs.length, broken: broken, errors: window.__pageErrors,
                                      widths: imgs.map(function (i) { return i.naturalWidth; })});
    document.body.appendChild(out);
  });
})();
</script>"""


def browser() -> str:
    """The headless browser binary, or skip the test."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(f"no headless browser found ({', '.join(BROWSERS)}); apt-get install chromium")


def check_page(page: Path, work: Path, timeout: float = 90.0) -> dict[str, Any]:
    """Load a copy of ``page`` with :data:`CHECK_SCRIPT` and return the check's result, plus the
    console lines Chromium logged (``console``)."""
    text = page.read_text(encoding="utf-8")
    if "<head>" not in text:
        raise AssertionError(f"{page}: no <head>")
    work.mkdir(parents=True, exist_ok=True)
    probe = work / "probe.html"
    probe.write_text(text.replace("<head>", "<head>" + CHECK_SCRIPT, 1), encoding="utf-8")
    cmd = [browser(), "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={work / 'profile'}", "--virtual-time-budget=10000", "--enable-logging=stderr",
           "--v=0", "--dump-dom", probe.resolve().as_uri()]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    m = re.search(r'<pre id="page-check">(.*?)</pre>', res.stdout, re.DOTALL)
    if m is None:
        raise AssertionError(f"no check result from {cmd[0]} (rc {res.returncode}):\n{res.stderr[-2000:]}")
    out: dict[str, Any] = json.loads(html.unescape(m.group(1)))
    out["console"] = [line for line in res.stderr.splitlines() if ":CONSOLE(" in line]
    return out
