"""Render the exported page of a paper-arm plan in headless Chromium and check the screenshot's pixels.

Colours are classified by hue (translucency and lighting change brightness and saturation, hardly
hue): magenta obstacles, red LfD trail, green adapted trail, and the arm's orange and blue links.
Without Chromium the test is skipped, except on CI (``CI`` set), where it fails.

Why Chromium is driven through the DevTools protocol, not ``--screenshot --virtual-time-budget``
(issue #23, "the browser test's Chromium hangs"). It is not state left by earlier tests: the hang
happens outside pytest, with a clean environment, a fresh profile and a session of its own, and it
follows the machine's load (2 cores shared). In a hung run Chromium has rendered (its GPU process read
the pixels back), then waits in poll forever and never takes the screenshot: the page's asynchronous
setup never finished (seen through DevTools: the document loaded, MeshCat's viewer built, the loader
still waiting, no error), and virtual time does not advance while a load is pending, so the budget
never expires. MeshCat's own page (one ``fetch`` of a data: URL per command) hung in 2 of 12 runs, a
page piping a Blob stream into ``Response.arrayBuffer`` in 4 of 17 with the budget and 5 of 5 with the
DevTools wait. The page now reads nothing that way (``lfdpso_pin.viz.page``: ``atob``, a writer into a
``DecompressionStream``, a reader loop): none of 12 runs hung with the old command at load 13-18, nor 10
with this test's wait at load 10-15. The test does not rely on virtual time either: it waits in real
time, with a deadline, for the page to say that its scene is built (``window.lfdpso_ready``), lets two
frames draw and asks for the screenshot; a page that stalls fails the test, saying how far it got.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import selectors
import shutil
import signal
import subprocess
import time

import matplotlib.colors as mcolors
import matplotlib.image as mimage
import numpy as np
import pytest

from lfdpso_pin import viz
from lfdpso_pin.demonstrations import min_jerk, paper_time
from lfdpso_pin.planner import Plan
from lfdpso_pin.robot import load_robot

pytestmark = pytest.mark.browser

WIDTH, HEIGHT = 1024, 768
TIMEOUT = 120.0  # s, real time for the whole screenshot; it takes ~5-15 s with SwiftShader on 2 cores

# Flags that render a MeshCat page on these machines: software WebGL (SwiftShader through ANGLE),
# no GPU, no network chatter; the DevTools protocol on a pipe (Chromium's fds 3 and 4), not a port.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    f"--window-size={WIDTH},{HEIGHT}",
    "--remote-debugging-pipe",
]

# Hue windows in degrees, minimum saturation and value (HSV).
CLASSES = {
    # OBSTACLE_COLORS: magenta 0xD81BE0 (hue 298), violet 0x7B3FE4 (262), pink 0xE0409A (328), at opacity 0.4
    "obstacle": ((250, 335), 0.25, 0.30),
    "red": ((350, 10), 0.60, 0.30),  # LFD_COLOR 0xE01010, hue 0
    "green": ((95, 145), 0.50, 0.25),  # ADAPTED_COLOR 0x10B020, hue 128
    "orange": ((22, 45), 0.50, 0.40),  # the forearm, rgb (0.95, 0.55, 0.10), hue 32
    "blue": ((205, 235), 0.40, 0.30),  # the upper arm, rgb (0.20, 0.40, 0.80), hue 220
}
# Minimum pixel counts, about a fifth of what a correct render shows (obstacles ~70000 px,
# trails ~5000 px each, forearm ~10000 px, upper arm ~2400 px of 786432).
MIN_PIXELS = {"obstacle": 15000, "red": 1000, "green": 1000, "orange": 2000, "blue": 400}


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


def make_plan(robot) -> Plan:
    """A min-jerk LfD motion to the paper's query (12, -4, 4) cm, a bent 'adapted' one, the paper's obstacles."""
    t = paper_time()
    q_lfd = min_jerk(robot.q_ref, robot.ik([0.12, -0.04, 0.04]), t)[0]
    s = (t - t[0]) / (t[-1] - t[0])
    q = np.clip(q_lfd + 0.4 * np.sin(np.pi * s)[:, None] ** 2, robot.lower, robot.upper)
    obstacles = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
    return Plan(
        t=t,
        q=q,
        ee=robot.fk_batch(q),
        q_lfd=q_lfd,
        ee_lfd=robot.fk_batch(q_lfd),
        fitness=np.ones(2),
        obstacles=obstacles,
        query=np.array([0.12, -0.04, 0.04]),
        collision_free=True,
        robot=robot,
    )


def chromium_env(home) -> dict:
    """A clean environment for Chromium: its own HOME and XDG folders, nothing inherited but PATH and the locale.

    Chromium reads and writes state outside ``--user-data-dir`` (``~/.config/chromium``, the fontconfig cache,
    crash reports) and reacts to variables earlier tests may have left (proxies, display, D-Bus): none of that may
    depend on which tests ran before this one.
    """
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LANG": "C.UTF-8", "HOME": str(home)}
    for name, sub in (("XDG_CONFIG_HOME", "config"), ("XDG_CACHE_HOME", "cache"), ("XDG_RUNTIME_DIR", "runtime")):
        (home / sub).mkdir(parents=True, exist_ok=True, mode=0o700)
        env[name] = str(home / sub)
    return env


PAGE_STATE = (
    "`${location.href.slice(0, 60)} readyState=${document.readyState} visibility=${document.visibilityState} "
    "viewer=${typeof viewer} stage=${window.lfdpso_stage} ready=${window.lfdpso_ready} error=${window.lfdpso_error}`"
)


class DevTools:
    """The Chrome DevTools protocol on Chromium's pipe: JSON messages ended by a NUL byte, each call answered by
    its id; every call waits at most until the deadline."""

    def __init__(self, proc: subprocess.Popen, deadline: float):
        self.proc, self.deadline, self.buf, self.last = proc, deadline, b"", 0
        self.sel = selectors.DefaultSelector()
        self.sel.register(proc.stdout, selectors.EVENT_READ)

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self.last += 1
        message = {"id": self.last, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        self.proc.stdin.write(json.dumps(message).encode() + b"\0")
        self.proc.stdin.flush()
        while True:
            while b"\0" not in self.buf:
                remaining = self.deadline - time.monotonic()
                if remaining <= 0 or not self.sel.select(remaining):
                    raise TimeoutError(f"no answer to {method} within {TIMEOUT} s")
                chunk = os.read(self.proc.stdout.fileno(), 1 << 20)
                if not chunk:
                    raise ConnectionError(f"chromium closed its DevTools pipe during {method}")
                self.buf += chunk
            raw, self.buf = self.buf.split(b"\0", 1)
            answer = json.loads(raw)
            if answer.get("id") == self.last:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]

    def evaluate(self, session: str, expression: str, **kw):
        result = self.call("Runtime.evaluate", session, expression=expression, returnByValue=True, **kw)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")


def wait_for_scene(devtools: DevTools, url: str) -> str:
    """Open ``url`` in a WIDTH x HEIGHT viewport and wait until the page has built its scene; its session id."""
    target = devtools.call("Target.createTarget", url="about:blank")["targetId"]
    session = devtools.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
    # The viewport, not the headless window (whose frame takes some of --window-size), is WIDTH x HEIGHT.
    devtools.call(
        "Emulation.setDeviceMetricsOverride", session, width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False
    )
    devtools.call("Page.navigate", session, url=url)
    while True:
        state = devtools.evaluate(session, "window.lfdpso_error || window.lfdpso_ready === true")
        if state is True:
            return session
        if isinstance(state, str):
            raise RuntimeError(f"the page failed to build its scene: {state}")
        if time.monotonic() > devtools.deadline - 5:
            devtools.deadline += 5  # time to ask the page how far it got
            where = devtools.evaluate(session, PAGE_STATE)
            raise TimeoutError(f"the page did not build its scene in time: {where}")
        time.sleep(0.2)


@contextlib.contextmanager
def open_page(chromium: str, html, profile, timeout: float = TIMEOUT):
    """Headless Chromium showing ``html`` once its scene is built: ``(devtools, session)``. Any failure fails the
    test with Chromium's log; Chromium's whole process group is killed after."""
    log = profile.parent / "chromium.log"
    # sh gives Chromium the DevTools pipe as its fds 3 (commands in) and 4 (answers out).
    cmd = ["sh", "-c", 'exec "$0" "$@" 3<&0 4>&1 </dev/null >/dev/null', chromium, *FLAGS, f"--user-data-dir={profile}"]
    with open(log, "wb") as err:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=err,
            env=chromium_env(profile.parent / "home"),
            start_new_session=True,
        )
        try:
            devtools = DevTools(proc, time.monotonic() + timeout)
            yield devtools, wait_for_scene(devtools, html.resolve().as_uri())
            devtools.call("Browser.close")
            proc.wait(timeout=30)
        except (TimeoutError, ConnectionError, RuntimeError, subprocess.TimeoutExpired) as exc:
            pytest.fail(f"chromium: {exc}; its log:\n{log.read_text(errors='replace')[-3000:]}")
        finally:
            # Chromium's helpers share its process group; none may outlive the test.
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
            for f in (proc.stdin, proc.stdout):
                f.close()


def screenshot(chromium: str, html, png, profile) -> float:
    """One headless screenshot of ``html`` once its scene is built, two frames drawn; the seconds it took."""
    start = time.monotonic()
    with open_page(chromium, html, profile) as (devtools, session):
        frames = "new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))"
        devtools.evaluate(session, frames, awaitPromise=True)
        shot = devtools.call("Page.captureScreenshot", session, format="png")
        png.write_bytes(base64.b64decode(shot["data"]))
    return time.monotonic() - start


def classify(rgb: np.ndarray) -> dict[str, np.ndarray]:
    hsv = mcolors.rgb_to_hsv(np.clip(rgb, 0.0, 1.0))
    hue, sat, val = hsv[..., 0] * 360.0, hsv[..., 1], hsv[..., 2]
    out = {}
    for name, ((h0, h1), s_min, v_min) in CLASSES.items():
        in_hue = (hue >= h0) & (hue <= h1) if h0 < h1 else (hue >= h0) | (hue <= h1)
        out[name] = in_hue & (sat >= s_min) & (val >= v_min)
    # The light grey gradient behind the scene (BACKGROUND_TOP/BOTTOM): unsaturated and bright.
    out["background"] = (sat < 0.06) & (val > 0.7)
    return out


@pytest.fixture(scope="module")
def chromium() -> str:
    path = find_chromium()
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but no chromium binary was found (apt-get install chromium)")
        pytest.skip("chromium is not installed")
    return path


def test_screenshot_shows_robot_obstacles_and_trails(chromium, tmp_path):
    robot = load_robot("paper-arm")
    html = viz.plan_to_html(make_plan(robot), robot, tmp_path / "plan.html")
    png = tmp_path / "plan.png"
    screenshot(chromium, html, png, tmp_path / "profile")

    img = mimage.imread(str(png))
    assert img.shape[:2] == (HEIGHT, WIDTH)
    masks = classify(img[..., :3].astype(float))
    counts = {k: int(m.sum()) for k, m in masks.items()}
    for name, minimum in MIN_PIXELS.items():
        assert counts[name] >= minimum, f"{name}: {counts[name]} px < {minimum}; all counts {counts}"

    # The camera frames the scene: what is not background spans most of the view (the top rows
    # hold MeshCat's "Open Controls" bar).
    scene = ~masks["background"]
    scene[:30] = False
    ys, xs = np.nonzero(scene)
    assert (xs.max() - xs.min()) > 0.45 * WIDTH and (ys.max() - ys.min()) > 0.45 * HEIGHT, counts
    # ... and nothing of it is cut by the left or right border.
    assert not scene[:, :3].any() and not scene[:, -3:].any()
    # The legend box (upper left): dark text on a light box, and its red, green and magenta swatches.
    corner = img[:150, :480, :3].astype(float)
    assert (corner.max(axis=2) < 0.3).sum() > 300, "no legend text in the upper left corner"
    swatches = {k: int(m[:150, :60].sum()) for k, m in classify(corner).items()}
    assert swatches["red"] > 20 and swatches["green"] > 20 and swatches["obstacle"] > 20, swatches


# Triangles of every mesh of a link's node, as three.js holds them after MeshCat parsed the page's commands.
TRIANGLES = """JSON.stringify(Object.fromEntries(["robot", "ghost"].flatMap((who) =>
    Object.entries(viewer.scene_tree.find(["meshcat", "lfdpso", who, "visuals"]).children).map(([name, node]) => {
        let n = 0;
        node.object.traverse((o) => {
            if (o.isMesh) n += (o.geometry.index ? o.geometry.index.count : o.geometry.attributes.position.count) / 3;
        });
        return [`${who}/${name}`, n];
    }))))"""


def test_mesh_page_builds_every_link_from_its_file(chromium, tmp_path):
    """The Panda's page with a ghost of its visual meshes: 22 nodes share 10 Collada files stored once in the page.
    In the browser, each link of robot and ghost holds as many triangles as Coal (assimp) reads from the link's
    file, so every command was rebuilt whole from its shared slices (assimp drops a few degenerate triangles:
    0.05 % at most on these files, where ColladaLoader keeps them)."""
    import coal
    from test_viz import swing_plan

    robot = load_robot("panda")
    html = viz.plan_to_html(swing_plan(robot), robot, tmp_path / "panda.html", ghost="visual")
    with open_page(chromium, html, tmp_path / "profile") as (devtools, session):
        drawn = json.loads(devtools.evaluate(session, TRIANGLES))
    assert len(drawn) == 2 * len(robot.visual_model.geometryObjects), sorted(drawn)
    for go in robot.visual_model.geometryObjects:
        reference = coal.MeshLoader().load(go.meshPath).num_tris
        assert drawn[f"robot/{go.name}"] == drawn[f"ghost/{go.name}"], go.name
        assert reference <= drawn[f"robot/{go.name}"] <= reference * 1.001, (go.name, reference, drawn)


MOMENT = 'document.getElementById("lfdpso-moment").textContent'
LEGEND_BOX = (
    "JSON.stringify((r => [r.right * devicePixelRatio, r.bottom * devicePixelRatio])"
    '(document.getElementById("lfdpso-legend").getBoundingClientRect()))'
)


def panda_episode(robot):
    """A Panda episode of 2 s at 5 ms (an online run's length and rate): the arm swings off its LfD (the
    ghost), two spheres cross its way. Built here, not simulated: the page is what is under test."""
    from lfdpso_pin.sim import Episode

    t = np.arange(401) * 0.005
    q_lfd = min_jerk(robot.q_ref, np.clip(robot.q_ref + 0.4, robot.lower, robot.upper), t)[0]
    s = t / t[-1]
    q = np.clip(q_lfd + 0.3 * np.sin(np.pi * s)[:, None] ** 2, robot.lower, robot.upper)
    ee = robot.fk_batch(q)
    mid = ee[len(t) // 2]
    centers = np.stack([mid + [0.15, -0.3 + 0.3 * s_, 0.0] for s_ in s])[:, None] + np.array([[0, 0, 0], [0, 0, 0.25]])
    return Episode(
        t=t, q=q, centers=centers, radii=np.array([0.05, 0.04]), distance=np.full(len(t), 0.02), collided=False,
        certified=True, swept=0.001, reached=True, t_reached=1.9, latency=[], cpu=[], call_times=[], stops=0,
        max_jump=0.0, q_lfd=q_lfd, t_lfd=t,
    )  # fmt: skip


def test_panda_episode_page_loads_and_says_what_it_shows(chromium, tmp_path):
    """#34 item 8: the Panda online episode's page (its visual meshes; 201 frames) is at most 5 MB, builds in
    headless Chromium, and its screenshot shows the moving spheres, the trails and the line saying which moment
    is on screen; every link of the robot holds its mesh."""
    robot = load_robot("panda")
    ep = panda_episode(robot)
    goal = robot.fk(ep.q[-1])
    html = viz.episode_to_html(ep, robot, goal, tmp_path / "episode.html")
    assert html.stat().st_size <= 5_000_000, html.stat().st_size
    png = tmp_path / "episode.png"
    # 11 Collada meshes parsed and drawn by SwiftShader: 60-140 s on the 2 loaded cores, hence a longer deadline.
    with open_page(chromium, html, tmp_path / "profile", timeout=3 * TIMEOUT) as (devtools, session):
        drawn = json.loads(devtools.evaluate(session, TRIANGLES.replace('["robot", "ghost"]', '["robot"]')))
        frames = "new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))"
        devtools.evaluate(session, frames, awaitPromise=True)
        moment = devtools.evaluate(session, MOMENT)
        legend = devtools.evaluate(session, LEGEND_BOX)
        shot = devtools.call("Page.captureScreenshot", session, format="png")
        png.write_bytes(base64.b64decode(shot["data"]))
    assert len(drawn) == len(robot.visual_model.geometryObjects) and min(drawn.values()) > 0, drawn
    assert moment.startswith("shown: t = ") and " s of 2.00 s" in moment, moment
    img = mimage.imread(str(png))
    # The scene only: the legend's swatches are of the same colours. The animation plays while the page is
    # taken, and the ghost robot walks along the red LfD trail, covering a part of it that depends on the
    # moment: the short red trail is asked to show, the longer green one to show at length.
    scene = np.ones(img.shape[:2], dtype=bool)
    right, bottom = (int(np.ceil(float(v))) for v in json.loads(legend))
    scene[:bottom, :right] = False
    counts = {k: int((m & scene).sum()) for k, m in classify(img[..., :3].astype(float)).items()}
    assert counts["obstacle"] > 2000 and counts["green"] > 300 and counts["red"] > 30, counts
