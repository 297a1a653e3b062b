"""The static page: MeshCat's self-contained HTML, made compact, with the title and legend box.

Private to :mod:`lfdpso_pin.viz`.
"""

from __future__ import annotations

import base64
import json
import re
import zlib

import numpy as np

from .scene import ADAPTED_COLOR, GHOST_RGBA, GOAL_COLOR, LFD_COLOR, OBSTACLE_COLOR, _obstacle_names


def _css(color: int) -> str:
    return f"#{color:06x}"


def _verdict_lines(report) -> list[str]:
    """What the plan's report (a PlanReport) says about clearance, in words (only what it holds)."""
    lines = []
    ee, arm = report.ee, report.arm
    if ee is not None and ee.collision_free is not None and ee.min_clearance_m is not None:
        ok, c = ee.collision_free, 1e3 * ee.min_clearance_m
        lines.append(
            f"end effector: {'clear' if ok else 'NOT clear'}, min clearance {c:.2f} mm (waypoints and sub-steps)"
        )
    if arm is not None and arm.collision_free is not None:
        if arm.collision_free:
            lines.append("whole arm: clear")
        else:
            n = arm.colliding_waypoints or 0
            where = f"{n} waypoints in contact" if n else "in contact between waypoints"
            # The Cartesian planner checks the end-effector point only (eq. 13).
            fix = "; plan in joint space to clear every link" if report.planner.space == "cartesian" else ""
            lines.append(f"whole arm: NOT clear ({where}){fix}")
    return lines


#: Obstacle names listed in the legend of a page; the rest are counted.
_LEGEND_NAMES = 12


def _obstacle_rows(plan, drawn, label) -> list[tuple[str, str, str]]:
    """Legend rows of the obstacles: one per colour, naming what is drawn in it (the first few names), after
    ``label`` when the caller gives one (an episode's "moving spheres")."""
    if not drawn or (label is not None and len({c for _, c in drawn}) == 1):
        names = _obstacle_names(plan)
        shown = ", ".join(names[:_LEGEND_NAMES]) + (
            f" and {len(names) - _LEGEND_NAMES} more" if len(names) > _LEGEND_NAMES else ""
        )
        return [(_css(OBSTACLE_COLOR), "disc", label or ("obstacles" + (f": {shown}" if names else "")))]
    by_color: dict[int, list[str]] = {}
    for name, color in drawn:
        by_color.setdefault(color, []).append(name)
    rows = []
    for color, names in by_color.items():
        shown = ", ".join(names[:_LEGEND_NAMES]) + (
            f" and {len(names) - _LEGEND_NAMES} more" if len(names) > _LEGEND_NAMES else ""
        )
        rows.append((_css(color), "disc", f"{label or 'obstacle' + ('s' if len(names) > 1 else '')}: {shown}"))
    return rows


#: The moment line of a static page, so that a screenshot says which moment it shows: the plan's time of the
#: animation (MeshCat 0.3.2's ``viewer.animator.time``, clip seconds, x the playback speed) while it plays and
#: where it stopped (its last frame once played, or where the time slider put it); before it starts, the still
#: frame the scene was built at.
_MOMENT_SCRIPT = """
<script>
(() => {{
    const m = {moment};
    const line = document.getElementById("lfdpso-moment");
    const tick = () => {{
        const a = window.viewer && viewer.animator;
        if (a && (a.playing || a.time > 0)) {{  // playing, or stopped where it was (its end, or a seek)
            const t = Math.min(m.t0 + a.time * m.speed, m.t1);
            const state = a.playing ? "playing" : "paused";
            line.textContent = `shown: t = ${{t.toFixed(2)}} s of ${{m.t1.toFixed(2)}} s (${{state}})`;
        }} else {{
            line.textContent = m.still;
        }}
        requestAnimationFrame(tick);
    }};
    tick();
}})();
</script>
"""


def _moment_html(moment: dict | None) -> str:
    if not moment:
        return ""
    return _MOMENT_SCRIPT.format(moment=json.dumps(moment))


def _overlay_html(
    plan, robot, title, ghost: bool, loop: bool, labels=None, *, drawn=None, goal_kind=None, moment=None
) -> str:
    """The title and legend box of a static page: upper left (MeshCat's controls are upper right);
    it lets mouse events through to the orbit controls.

    ``drawn``: the obstacles' (name, colour) as drawn; ``goal_kind``: "position" or "pose" (a goal marker
    row, and the tool frame's); ``moment``: ``t0``, ``t1``, ``speed`` and ``still`` (the text of the still frame)
    for the line that says which moment the scene shows."""
    from html import escape

    from ..planning.report import as_report

    if title is None:
        g = np.asarray(plan.query, dtype=float).ravel()
        goal = f" to goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}) m" if g.size == 3 else ""
        title = f"lfdpso_pin plan: {getattr(robot, 'name', 'robot')}{goal}"
    labels = labels or {}
    rows = [
        (_css(LFD_COLOR), "line", labels.get("lfd", "LfD end-effector path (before adaptation)")),
        (_css(ADAPTED_COLOR), "line", labels.get("adapted", "adapted end-effector path (the plan)")),
        *_obstacle_rows(plan, drawn, labels.get("obstacles")),
    ]
    if goal_kind is not None:
        frame = ", its frame's axes" if goal_kind == "pose" else ""
        rows.append(
            (
                _css(GOAL_COLOR),
                "disc",
                f"goal ({goal_kind}{frame}); axes on the arm: the tool frame (x red, y green, z blue)",
            )
        )
    if ghost:
        r, g_, b, _ = (int(255 * c) for c in GHOST_RGBA)
        rows.append((f"rgb({r}, {g_}, {b})", "disc", labels.get("ghost", "ghost robot: the LfD motion")))
    items = "".join(
        f'<div><span style="display:inline-block;width:18px;height:{4 if kind == "line" else 12}px;'
        f"background:{color};opacity:{0.55 if kind == 'disc' else 1};border-radius:{0 if kind == 'line' else 6}px;"
        f'margin-right:6px;vertical-align:middle"></span>{escape(text)}</div>'
        for color, kind, text in rows
    )
    verdict = "".join(f"<div>{escape(line)}</div>" for line in _verdict_lines(as_report(getattr(plan, "report", None))))
    hint = "animation loops" if loop else "animation plays once: Open Controls, Animations, play to replay"
    still = escape(moment["still"]) if moment else ""
    return (
        f'\n<div id="lfdpso-legend" style="position:fixed;left:8px;top:8px;z-index:10;'
        "pointer-events:none;background:rgba(255,255,255,0.75);border-radius:4px;padding:4px 8px;"
        'font:11px/1.4 sans-serif;color:#222;max-width:45%">'
        f'<div style="font-weight:bold;font-size:12px">{escape(title)}</div>{items}'
        f'<div style="margin-top:3px">{verdict}</div>'
        + (f'<div id="lfdpso-moment" style="font-weight:bold">{still}</div>' if moment else "")
        + f'<div style="color:#666">drag to orbit, scroll to zoom; {escape(hint)}</div></div>\n'
        + _moment_html(moment)
    )


# ---------------------------------------------------------------------------------------- compact page
# MeshCat 0.3.2's static page replays the scene as one statement per command, each a base64 data URL
# of the command's msgpack bytes. Nothing is repeated per animation frame (an animation carries
# transforms only), but every mesh file travels whole in its set_object command: Collada files are
# XML text (a UR10's seven visual meshes are 8.9 MB of it, 12 MB in base64), and a mesh used twice (the
# Panda's two fingers, a robot and a ghost drawn with the same meshes) travels twice.
_COMMAND = re.compile(
    r'\s*fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
    r"\.then\(res => res\.arrayBuffer\(\)\)\s*"
    r"\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);"
)
_VIEWER = 'var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));'
#: Values of a command (strings, byte strings, typed arrays) at least this long are stored once in the
#: page, however many commands carry them.
_SHARED_BYTES = 1024

# The loader: decode the one zlib stream (atob, DecompressionStream: Chromium 80, Firefox 113, Safari
# 16.4), rebuild each command from its slices of it, and hand the commands to the viewer in MeshCat's order;
# then ``window.lfdpso_ready`` is true (what a screenshot waits for), or ``window.lfdpso_error`` says why not
# (``window.lfdpso_stage``: how far the loader got).
# JavaScript streams only, no fetch() and no Blob: on a loaded machine, headless Chromium sometimes never
# finished MeshCat's per-command fetch of a data: URL, nor a Blob stream piped into Response.arrayBuffer,
# and a screenshot waiting for the page then waited forever (tests/test_browser.py).
_LOADER = """
(async () => {{
    const stream = Uint8Array.from(atob("{stream}"), (c) => c.charCodeAt(0));
    const commands = {commands};
    window.lfdpso_stage = "inflate";
    const inflater = new DecompressionStream("deflate");
    const writer = inflater.writable.getWriter();
    writer.write(stream).catch(() => {{}});  // not awaited: the reader below drains what it writes
    writer.close().catch(() => {{}});
    const reader = inflater.readable.getReader();
    const chunks = [];
    let total = 0;
    for (let part = await reader.read(); !part.done; part = await reader.read()) {{
        chunks.push(part.value);
        total += part.value.length;
    }}
    const data = new Uint8Array(total);
    for (let i = 0, at = 0; i < chunks.length; at += chunks[i].length, i++) data.set(chunks[i], at);
    window.lfdpso_stage = "replay";
    for (const slices of commands) {{
        let size = 0;
        for (let i = 1; i < slices.length; i += 2) size += slices[i];
        const command = new Uint8Array(size);
        for (let i = 0, at = 0; i < slices.length; i += 2) {{
            command.set(data.subarray(slices[i], slices[i] + slices[i + 1]), at);
            at += slices[i + 1];
        }}
        viewer.handle_command_bytearray(command);
    }}
    window.lfdpso_ready = true;
}})().catch((error) => {{
    window.lfdpso_error = String(error);
    document.body.insertAdjacentHTML("beforeend", '<pre style="position:fixed;bottom:8px;left:8px">'
        + "this page needs a browser with DecompressionStream: " + window.lfdpso_error + "</pre>");
}});
"""


def _large_values(obj, out: list) -> list:
    """The msgpack values of a decoded command that are worth sharing (long strings, bytes, typed arrays)."""
    import umsgpack

    if isinstance(obj, dict):
        for v in obj.values():
            _large_values(v, out)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _large_values(v, out)
    elif isinstance(obj, str | bytes) and len(obj) >= _SHARED_BYTES:
        out.append(obj)
    elif isinstance(obj, umsgpack.Ext) and len(obj.data) >= _SHARED_BYTES:
        out.append(obj)
    return out


def _compact_page(html: str) -> str:
    """MeshCat's static page with its commands in one compressed stream, each shared value stored once.

    Every command is cut into slices: its long values (mesh files, vertex and index arrays), each stored
    once in the stream whatever number of commands use it, and the bytes between them. The stream is
    zlib-compressed (Collada XML shrinks ~3x) and base64-encoded once; the page rebuilds each command's
    msgpack bytes, identical to MeshCat's, and replays the commands in MeshCat's order. A page whose
    layout is not MeshCat 0.3.2's is returned unchanged.
    """
    import umsgpack

    blobs = _COMMAND.findall(html)
    if not blobs or html.count(_VIEWER) != 1:
        return html
    pieces: dict[bytes, int] = {}  # shared value -> its offset in the stream
    stream = bytearray()
    commands = []

    def store(piece: bytes, shared: bool) -> list[int]:
        if not shared:
            stream.extend(piece)
            return [len(stream) - len(piece), len(piece)]
        if piece not in pieces:
            pieces[piece] = len(stream)
            stream.extend(piece)
        return [pieces[piece], len(piece)]

    for blob in blobs:
        cmd = base64.b64decode(blob)
        slices, at = [], 0
        for value in _large_values(umsgpack.unpackb(cmd), []):
            packed = umsgpack.packb(value)
            k = cmd.find(packed, at)
            if k < 0:  # not where the encoding puts it: keep the rest of the command as it is
                break
            if k > at:
                slices += store(cmd[at:k], False)
            slices += store(packed, True)
            at = k + len(packed)
        if at < len(cmd):
            slices += store(cmd[at:], False)
        commands.append(slices)
    loader = _LOADER.format(
        stream=base64.b64encode(zlib.compress(bytes(stream))).decode("ascii"),
        commands=json.dumps(commands, separators=(",", ":")),
    )
    body = _COMMAND.sub("", html)
    return body.replace(_VIEWER, _VIEWER + loader, 1)
