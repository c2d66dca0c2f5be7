"""A small WebDriver client for the browser tests: headless Chromium through chromedriver.

WebDriver (W3C) is JSON over HTTP, so the standard library is enough; the tests need no
package from a registry. `Browser` starts chromedriver on a free loopback port, opens one
session and ends both on exit. Tests exit with SKIP (77, ctest's SKIP_RETURN_CODE) when
Chromium or chromedriver is not installed, so a machine without them reports the test skipped
instead of passing it.
"""

import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

SKIP = 77
# The W3C name of the key that marks a web element in JSON.
ELEMENT_KEY = "element-6066-11e4-a52e-4f735466cecf"


def skip(message):
    print("SKIPPED: " + message)
    sys.exit(SKIP)


def fail(message):
    print("FAILED: " + message)
    sys.exit(1)


def find_browser():
    """(chromium, chromedriver) paths, or a skip naming what is missing. WOC_CHROMIUM and
    WOC_CHROMEDRIVER, when set, name them instead of PATH."""
    chromium = os.environ.get("WOC_CHROMIUM") or shutil.which("chromium")
    driver = os.environ.get("WOC_CHROMEDRIVER") or shutil.which("chromedriver")
    missing = [name for name, path in (("chromium", chromium), ("chromedriver", driver))
               if not path or not os.access(path, os.X_OK)]
    if missing:
        skip(" and ".join(missing) + " not installed (Debian: apt-get install chromium "
             "chromium-driver, or sh scripts/setup.sh --no-build)")
    return chromium, driver


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class WebDriverError(Exception):
    pass


class Browser:
    """One headless Chromium session. Use as a context manager."""

    def __init__(self, width=1280, height=900):
        self.chromium, self.driver = find_browser()
        self.size = (width, height)
        self.port = free_port()
        self.process = None
        self.session = None
        self.profile = tempfile.mkdtemp(prefix="woc-chromium-")

    def __enter__(self):
        self.process = subprocess.Popen([self.driver, "--port=%d" % self.port],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self._wait_for_driver()
        args = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=%d,%d" % self.size, "--user-data-dir=" + self.profile,
                # file:// pages must not reach the network; nothing here needs it.
                "--no-proxy-server", "--allow-file-access-from-files"]
        capabilities = {"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": self.chromium, "args": args}}}}
        self.session = self._call("POST", "/session", capabilities)["sessionId"]
        return self

    def __exit__(self, *exc):
        try:
            if self.session:
                self._call("DELETE", "/session/" + self.session)
        except Exception:
            pass  # The driver is stopped below either way.
        if self.process:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
        shutil.rmtree(self.profile, ignore_errors=True)

    def _wait_for_driver(self):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                fail("chromedriver exited at start with status %d" % self.process.returncode)
            try:
                self._call("GET", "/status")
                return
            except (OSError, WebDriverError):
                time.sleep(0.2)
        fail("chromedriver did not answer on port %d within 30 s" % self.port)

    def _call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request("http://127.0.0.1:%d%s" % (self.port, path), data=data,
                                         method=method,
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=120) as response:
                return json.loads(response.read() or b"{}").get("value")
        except urllib.error.HTTPError as error:
            detail = error.read().decode(errors="replace")
            raise WebDriverError("%s %s: HTTP %d: %s" % (method, path, error.code, detail[:500]))

    def _session_call(self, method, path, body=None):
        return self._call(method, "/session/%s%s" % (self.session, path), body)

    # Navigation and scripts.
    def open(self, url):
        self._session_call("POST", "/url", {"url": url})

    def open_file(self, path):
        self.open("file://" + os.path.abspath(path))

    def refresh(self):
        self._session_call("POST", "/refresh", {})

    def run(self, script, *args):
        """Runs `script` (a function body; arguments as `arguments[i]`) and returns its value."""
        return self._session_call("POST", "/execute/sync", {"script": script, "args": list(args)})

    def wait_for(self, script, timeout_s=20, what="a condition"):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = self.run(script)
            if value:
                return value
            time.sleep(0.1)
        fail("timed out after %d s waiting for %s" % (timeout_s, what))

    # Elements.
    def find_all(self, css):
        found = self._session_call("POST", "/elements", {"using": "css selector", "value": css})
        return [element[ELEMENT_KEY] for element in found]

    def find(self, css):
        found = self.find_all(css)
        if not found:
            fail("no element matches '%s'" % css)
        return found[0]

    def click(self, element):
        self._session_call("POST", "/element/%s/click" % element, {})

    def text(self, element):
        return self._session_call("GET", "/element/%s/text" % element)

    def send_keys(self, text):
        """Types `text` into whatever has the focus (W3C key actions)."""
        actions = []
        for ch in text:
            actions += [{"type": "keyDown", "value": ch}, {"type": "keyUp", "value": ch}]
        self._session_call("POST", "/actions", {"actions": [
            {"type": "key", "id": "keyboard", "actions": actions}]})
        self._session_call("DELETE", "/actions")

    # Pictures.
    def screenshot(self, path):
        png = base64.b64decode(self._session_call("GET", "/screenshot"))
        with open(path, "wb") as out:
            out.write(png)
        print("screenshot: " + os.path.abspath(path))
        return path

    def wait_for_images(self):
        """Waits until every <img> finished loading; fails listing those that did not load."""
        self.wait_for("return Array.from(document.images).every(i => i.complete);",
                      what="the images to load")
        broken = self.run("return Array.from(document.images).filter(i => !(i.naturalWidth > 0))"
                          ".map(i => i.getAttribute('src'));")
        if broken:
            fail("%d image(s) did not load: %s" % (len(broken), ", ".join(broken[:10])))
        return self.run("return document.images.length;")

    def load_lazy_images(self):
        """Makes every loading="lazy" image load now (off-screen and hidden ones too), so that
        wait_for_images covers them all."""
        self.run("Array.from(document.images).forEach(i => i.loading = 'eager');")
