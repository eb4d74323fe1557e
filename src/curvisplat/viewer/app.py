"""The viewer's web page: a trame app (vuetify 3 layout, trame-rca for the frames,
trame-color-opacity-editor for the transfer function) around a
:class:`~.session.ViewerSession`.

State the page shares with the server (its names are the page's interface):
``field``/``fields``, ``preset``/``presets``, ``color_nodes`` and ``opacity_nodes``
(the editor's points, in the field's units), ``scalar_range``, ``histogram``,
``unit_distance``, ``background``, ``shade``, ``blocks``/``visible_blocks``, ``shot_width`` and
``shot_height``, and, set by the server after each frame, ``frames`` (a count),
``frame_ms``, ``frame_kind`` and ``camera`` (the still frame's camera file object);
for a time series ``n_steps``, ``step`` and ``playing``.
Triggers: ``view`` (reset or an axis view), ``set_camera`` (a camera file object),
``screenshot``, ``camera_file`` and ``tf_file`` (the files, for download).
"""

from __future__ import annotations

import asyncio
import itertools
import logging

from .navigation import AXIS_VIEWS
from .session import Frame, ViewerMessageError, ViewerSession
from .stream import FrameStream

LOG = logging.getLogger("curvisplat.view")
AREA = "curvisplat-view"
#: seconds between steps while a series plays
PLAY_PERIOD_S = 0.25
_NAMES = itertools.count()


def colorbar_css(color_nodes: list[list[float]], lo: float, hi: float) -> str:
    """A CSS linear gradient (left to right) of the colour points over [lo, hi]."""
    span = (hi - lo) or 1.0
    stops = []
    for x, r, g, b in (node[:4] for node in color_nodes):
        pct = min(100.0, max(0.0, 100.0 * (x - lo) / span))
        stops.append(f"rgb({255 * r:.0f},{255 * g:.0f},{255 * b:.0f}) {pct:.1f}%")
    return f"height: 12px; background: linear-gradient(to right, {', '.join(stops)});"


def build(session: ViewerSession, title: str = "curvisplat"):
    """A trame server showing ``session``; returns (server, layout, stream).

    The server is not started: :func:`serve` runs it, or in Jupyter displaying the
    layout does."""
    import os

    from trame.app import get_server
    from trame.ui.vuetify3 import SinglePageWithDrawerLayout
    from trame.widgets import color_opacity_editor, html, rca
    from trame.widgets import vuetify3 as v3

    os.environ.setdefault("TRAME_ARGS", "")  # the server reads no command line of its own
    server = get_server(f"curvisplat-{next(_NAMES)}", client_type="vue3")
    state, ctrl = server.state, server.controller

    def publish_tf() -> None:
        lo, hi = session.scalar_range
        state.color_nodes = session.tf.rgb_points.tolist()
        state.opacity_nodes = session.tf.opacity_points.tolist()
        state.colorbar_style = colorbar_css(state.color_nodes, lo, hi)
        state.unit_distance = f"{session.unit_distance:.6g}"

    def publish_field() -> None:
        lo, hi = session.scalar_range
        state.field = session.field
        state.scalar_range = [lo, hi]
        state.range_text = [f"{lo:.4g}", f"{hi:.4g}"]
        state.histogram = session.histogram()
        state.n_points = session.splats.n_points
        publish_tf()

    def on_frame(frame: Frame, still: bool) -> None:
        with state:
            state.frames = stream.frames
            state.frame_ms = round(frame.ms, 1)
            state.frame_kind = "still" if still else (
                "coarse" if frame.budget or frame.scale < 1 else "moving"
            )  # fmt: skip
            if still:
                state.camera = session.camera(*stream.size).to_dict()

    stream = FrameStream(session, AREA, on_frame)

    def reject(exc: Exception) -> None:
        LOG.warning("rejected a message: %s", exc)
        state.last_error = str(exc)

    state.update(
        {
            "fields": session.fields,
            "presets": list(session.presets),
            "preset": session.preset,
            "background": session.background,
            "blocks": [{"title": f"block {b}", "value": b} for b in session.blocks],
            "visible_blocks": list(session.visible),
            "shot_width": 1024,
            "shot_height": 1024,
            "frames": 0,
            "frame_ms": 0.0,
            "frame_kind": "",
            "camera": None,
            "last_error": "",
            "n_steps": 0 if session.series is None else len(session.series),
            "step": session.step,
            "playing": False,
            "shade": session.options.shade,
        }
    )
    publish_field()

    def checked(setter, value, key: str | None = None, current=None) -> bool:
        """Give a client's ``value`` to a session setter; a malformed one is logged,
        the state ``key`` set back to ``current()``, and False returned."""
        try:
            setter(value)
        except ViewerMessageError as exc:
            reject(exc)
            if key is not None:
                state[key] = current()
            return False
        return True

    @state.change("field")
    def _field(field, **_):
        checked(session.set_field, field)
        publish_field()
        stream.request()

    @state.change("preset")
    def _preset(preset, **_):
        checked(session.set_preset, preset, "preset", lambda: session.preset)
        publish_tf()
        stream.request()

    @state.change("color_nodes", "opacity_nodes")
    def _nodes(color_nodes, opacity_nodes, **_):
        if color_nodes == session.tf.rgb_points.tolist() and (
            opacity_nodes == session.tf.opacity_points.tolist()
        ):
            return
        try:
            session.set_transfer_function(color_nodes, opacity_nodes)
        except ViewerMessageError as exc:
            reject(exc)
            publish_tf()
            return
        lo, hi = session.scalar_range
        state.colorbar_style = colorbar_css(session.tf.rgb_points.tolist(), lo, hi)
        stream.request()

    @state.change("unit_distance")
    def _unit(unit_distance, **_):
        try:
            value = float(unit_distance)
        except (TypeError, ValueError):
            reject(ViewerMessageError(f"opacity unit distance must be a number: {unit_distance!r}"))
            return
        if value != session.unit_distance and checked(session.set_unit_distance, value):
            stream.request()

    @state.change("background")
    def _background(background, **_):
        checked(session.set_background, background, "background", lambda: session.background)
        stream.request()

    @state.change("shade")
    def _shade(shade, **_):
        if checked(session.set_shade, shade, "shade", lambda: session.options.shade):
            stream.request()

    @state.change("visible_blocks")
    def _blocks(visible_blocks, **_):
        checked(session.set_visible_blocks, visible_blocks, "visible_blocks",
                lambda: list(session.visible))  # fmt: skip
        state.n_points = session.splats.n_points
        stream.request()

    @state.change("step")
    def _step(step, **_):
        if checked(session.set_step, step, "step", lambda: session.step):
            stream.request(moving=bool(state.playing))

    player: dict[str, asyncio.Task | None] = {"task": None}

    async def play() -> None:
        while state.playing and state.n_steps > 1:
            await asyncio.sleep(PLAY_PERIOD_S)
            with state:
                state.step = (session.step + 1) % state.n_steps

    @state.change("playing")
    def _playing(playing, **_):
        task = player["task"]
        if playing and (task is None or task.done()):
            player["task"] = asyncio.get_running_loop().create_task(play())
        elif not playing:
            stream.request()  # the still frame of the step shown

    @ctrl.trigger("view")
    def _view(name):
        checked(session.handle_view, name)
        stream.request()

    @ctrl.trigger("set_camera")
    def _set_camera(doc):
        checked(session.set_camera, doc)
        stream.request()

    def _guarded(make, *args):
        try:
            return make(*args)
        except ViewerMessageError as exc:
            reject(exc)
            return None

    ctrl.trigger("screenshot")(lambda w, h: _guarded(session.screenshot, w, h))
    ctrl.trigger("camera_file")(lambda w, h: _guarded(session.camera_file, w, h))
    ctrl.trigger("tf_file")(lambda: session.tf_file())

    @ctrl.add("on_server_ready")
    def _ready(**_):
        ctrl.rc_area_register(stream)
        stream.start()

    state.trame__title = title
    with SinglePageWithDrawerLayout(server, full_height=True) as layout:
        layout.title.set_text(title)
        with layout.toolbar:
            v3.VSpacer()
            v3.VBtn(icon="mdi-restore", click="trigger('view', ['reset'])", title="reset the view")
            for name in AXIS_VIEWS:
                v3.VBtn(
                    name.upper() if name != "iso" else "iso",
                    variant="text",
                    click=f"trigger('view', ['{name}'])",
                    classes="view-" + name.replace("+", "p").replace("-", "m"),
                )
            with v3.VBtnToggle(v_model=("background",), mandatory=True, density="compact"):
                v3.VBtn("black", value="black", classes="bg-black-btn")
                v3.VBtn("white", value="white", classes="bg-white-btn")
        with layout.drawer as drawer:
            drawer.width = 360
            with v3.VContainer(classes="pa-3"):
                v3.VSelect(label="field", v_model=("field",), items=("fields",),
                           density="compact", classes="field-select")  # fmt: skip
                v3.VSelect(label="colormap", v_model=("preset",), items=("presets",),
                           density="compact")  # fmt: skip
                color_opacity_editor.ColorOpacityEditor(
                    v_model_colorNodes=("color_nodes",),
                    v_model_opacityNodes=("opacity_nodes",),
                    scalar_range=("scalar_range",),
                    histograms=("histogram",),
                    show_histograms=True,
                    background_shape="histograms",
                    style="width: 100%; height: 180px;",
                    classes="tf-editor",
                )
                html.Div("{{ range_text[0] }} .. {{ range_text[1] }}", classes="text-caption")
                v3.VTextField(label="opacity unit distance (world units)",
                              v_model=("unit_distance",), density="compact",
                              classes="unit-distance")  # fmt: skip
                v3.VSwitch(
                    label="shading (headlight)",
                    v_model=("shade",),
                    density="compact",
                    hide_details=True,
                    color="primary",
                    classes="shade-switch",
                )
                v3.VSelect(
                    v_if="blocks.length > 1",
                    label="visible blocks",
                    v_model=("visible_blocks",),
                    items=("blocks",),
                    multiple=True,
                    chips=True,
                    density="compact",
                )
                v3.VDivider(classes="my-2")
                html.Div("save", classes="text-subtitle-2")
                with v3.VRow(dense=True):
                    with v3.VCol():
                        v3.VTextField(label="width", v_model_number=("shot_width",),
                                      type="number", density="compact")  # fmt: skip
                    with v3.VCol():
                        v3.VTextField(label="height", v_model_number=("shot_height",),
                                      type="number", density="compact")  # fmt: skip
                v3.VBtn(
                    "screenshot",
                    classes="save-screenshot ma-1",
                    click="utils.download('curvisplat.png', "
                    "trigger('screenshot', [shot_width, shot_height]), 'image/png')",
                )
                v3.VBtn(
                    "camera",
                    classes="save-camera ma-1",
                    click="utils.download('camera.json', "
                    "trigger('camera_file', [shot_width, shot_height]), 'application/json')",
                )
                v3.VBtn(
                    "transfer function",
                    classes="save-tf ma-1",
                    click="utils.download('tf.json', trigger('tf_file'), 'application/json')",
                )
                with v3.VRow(v_if="n_steps > 1", dense=True, classes="align-center mt-1"):
                    v3.VBtn(
                        icon=("playing ? 'mdi-pause' : 'mdi-play'",),
                        click="playing = !playing",
                        density="compact",
                        classes="play-button",
                    )
                    v3.VSlider(
                        v_model_number=("step",),
                        min=0,
                        max=("n_steps - 1",),
                        step=1,
                        label=("`step ${step + 1} / ${n_steps}`",),
                        hide_details=True,
                        density="compact",
                        classes="step-slider",
                    )
                html.Div("{{ n_points }} splats", classes="text-caption mt-2")
                html.Div("{{ last_error }}", v_if="last_error",
                         classes="text-caption text-error")  # fmt: skip
        with layout.content:
            with html.Div(style="position: relative; width: 100%; height: 100%;"):
                rca.RemoteControlledArea(
                    name=AREA,
                    display="image",
                    event_throttle_ms=8,
                    classes="view-area",
                    style="position: absolute; inset: 0;",
                )
                html.Div(
                    "{{ frame_ms }} ms",
                    classes="frame-time",
                    style="position: absolute; top: 6px; right: 10px; font: 12px monospace;"
                    " color: #888; pointer-events: none;",
                )
                with html.Div(
                    style="position: absolute; bottom: 10px; left: 12px; width: 240px;"
                    " font: 12px sans-serif; color: #888; pointer-events: none;",
                    classes="colorbar",
                ):
                    html.Div(style=("colorbar_style",), classes="colorbar-ramp")
                    html.Div("{{ field }}: {{ range_text[0] }} .. {{ range_text[1] }}")
    return server, layout, stream


def serve(
    session: ViewerSession,
    host: str = "127.0.0.1",
    port: int = 8080,
    open_browser: bool = True,
    on_ready=None,
) -> None:
    """Run the viewer until interrupted (blocking). ``on_ready(url)`` is called once
    the server listens; by default it prints the URL."""
    server, _, _ = build(session)

    def ready(**_):
        url = f"http://{host}:{server.port}/"
        if on_ready is not None:
            on_ready(url)
        else:
            print(f"curvisplat view: {url}", flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(url)

    server.controller.on_server_ready.add(ready)
    server.start(
        host=host,
        port=port,
        open_browser=False,
        show_connection_info=False,
        disable_logging=True,
    )


def _session_of(data, scalar, tf, background, options) -> ViewerSession:
    """A session for what :func:`view` accepts."""
    import os

    from ..errors import ParameterError
    from ..splatset import SplatSet

    if data is None:
        from ..datasets import blunt_fin_paths

        data = blunt_fin_paths()
    if isinstance(data, str | os.PathLike) or (
        isinstance(data, tuple) and all(isinstance(p, str | os.PathLike) for p in data)
    ):
        from ..io import detect_format, read_blocks

        paths = (data,) if not isinstance(data, tuple) else data
        if detect_format(paths[0]) == "splats":
            data = SplatSet.load(paths[0])
        else:
            data = read_blocks(*paths)
    if isinstance(data, SplatSet):
        return ViewerSession(data, None, tf, background, options)
    from ..io import as_blocks
    from ..sampling import resample

    grids = as_blocks(data)
    name = grids[0].field_name(scalar or "density")
    if not isinstance(name, str):
        raise ParameterError(f"scalar must be a field name, got {scalar!r}")
    splats = resample(grids if len(grids) > 1 else grids[0], name)
    return ViewerSession(splats, grids, tf, background, options)


def view(
    data=None,
    scalar: str | None = None,
    tf=None,
    background: str = "black",
    options=None,
    host: str = "127.0.0.1",
    port: int = 0,
):
    """Show the interactive viewer.

    In Jupyter (JupyterLab, Notebook, VS Code: any running event loop) the server starts
    in the background and the returned layout displays the viewer inline; elsewhere
    this serves until interrupted, as ``curvisplat view`` does.

    Parameters
    ----------
    data : SplatSet, grid, list of blocks, file name, or (grid file, solution file)
        Default the bundled blunt fin. A grid is resampled (:func:`curvisplat.resample`)
        and stays known, so every field of it can be shown.
    scalar : str, optional
        The field to resample a grid for (default density).
    tf : TransferFunction, optional
    background : {"black", "white"}
    options : RenderOptions, optional
    host : str, default: "127.0.0.1"
        The address to listen on: this machine only unless told otherwise.
    port : int, default: 0 (any free port)

    Returns
    -------
    The trame layout in Jupyter (display it, or ``await layout.ready`` and read
    ``layout.url``); None elsewhere, after the server stops.
    """
    import asyncio

    from . import require_trame

    require_trame()
    session = _session_of(data, scalar, tf, background, options)
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        serve(session, host, port or 8080, open_browser=True)
        return None
    import threading

    server, layout, _ = build(session)
    server.start(
        exec_mode="task",
        thread=threading.current_thread() is not threading.main_thread(),  # no signals there
        host=host,
        port=port,
        open_browser=False,
        show_connection_info=False,
        disable_logging=True,
        timeout=0,
    )
    return layout
