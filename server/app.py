"""The HTTP service: ``POST /v1/render``, display profiles, health and metrics.

``create_app`` builds everything from a :class:`ServerSettings`; the lifespan
owns the render worker (one thread, one GL context). Errors are mapped to
responses in ``server/errors.py`` only.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import secrets
import time
from collections.abc import AsyncIterator, Sequence
from concurrent.futures import Future
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Query, Request, Response
from fastapi import Path as PathParameter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from fastapi.security import HTTPBearer
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    Info,
    generate_latest,
)
from pydantic import TypeAdapter
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.formparsers import MultiPartException, parse_options_header
from starlette.requests import ClientDisconnect
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from renderer import __version__, io
from renderer.atlas import compose, panel_layout
from renderer.budget import DepthBudget, frame_budget
from renderer.color import is_srgb
from renderer.errors import InputError, ProfileError, did_you_mean
from renderer.io import stores_srgb
from renderer.loading import LoadedFrame
from renderer.lookingglass import parse_visual_json, profile_from_calibration
from renderer.patterns import PATTERNS, pattern_views
from renderer.pipeline import Renderer
from renderer.profiles import (
    PROFILE_NAME_RULE,
    Profile,
    available_profiles,
    case_twin_problem,
    check_sets_something,
    command_word_problem,
    is_profile_name,
    is_shipped,
    load_profile,
    loads_json,
    parse_profile,
    profile_to_toml,
    shadowing_files,
)
from renderer.resources import configs_dir
from renderer.views import MAX_VIEWS, PANEL_ONLY_METHODS
from server.errors import (
    ERROR_RESPONSES,
    ServiceError,
    error_response,
    install_error_handlers,
    log,
    response_for,
)
from server.images import EXTENSIONS, MEDIA_TYPES, DecodeBudget, decode_frame, encode
from server.options import (
    BUDGET_OPTIONS,
    INPUT_FIELDS,
    OptionsError,
    RenderOptions,
    check_texture_limit,
    flags_as_fields,
    lens_shows_note,
    panel_aspect_note,
    parse_options,
    unshown_view_note,
)
from server.settings import ServerSettings
from server.worker import QueueFull, RenderWorker, Reservation

OUTPUTS = ("panel", "atlas")
FORM_FIELDS = ("output", "format", "bit_depth")
"""The render form's text fields that are not render options: what the answer is."""
RENDER_FORM_FIELDS = (*FORM_FIELDS, *RenderOptions.model_fields)
"""Every text field of the render form (the budget's form too)."""
FORMATS = ("png", "tiff", "exr")
LOSSY_FORMATS = ("jpeg", "jpg", "webp")


class Metrics:
    """Prometheus collectors of one app (own registry: two apps in one process stay apart)."""

    def __init__(self, worker: RenderWorker) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "lentimux_http_requests",
            "HTTP requests by route and status",
            ["route", "method", "status"],
            registry=self.registry,
        )
        self.render_seconds = Histogram(
            "lentimux_render_seconds",
            "Time in the render worker per job that ran (done, failed or interrupted; renders, "
            "patterns and budgets)",
            registry=self.registry,
            buckets=(0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30),
        )
        self.queue_depth = Gauge(
            "lentimux_queue_depth", "Render jobs waiting", registry=self.registry
        )
        self.queue_depth.set_function(lambda: worker.depth)
        self.busy = Gauge(
            "lentimux_render_busy", "1 while the render worker runs a job", registry=self.registry
        )
        self.busy.set_function(lambda: int(worker.busy))
        self.jobs = Counter(
            "lentimux_render_jobs",
            "Render jobs by outcome: done, failed, skipped (dropped before they ran) or "
            "interrupted (stopped before their end: no one waited for them any more)",
            ["outcome"],
            registry=self.registry,
        )
        for outcome in ("done", "failed", "skipped", "interrupted"):
            self.jobs.labels(outcome)  # listed at 0 from the start
        worker.on_outcome = self._job_ended
        worker.on_job_seconds = self.render_seconds.observe
        self.gl = Info("lentimux_gl", "GL renderer of the render worker", registry=self.registry)

    def _job_ended(self, outcome: str) -> None:
        self.jobs.labels(outcome).inc()
        if outcome == "interrupted":
            log.info("a render no one waited for any more was stopped before its end")


class CountRequests:
    """Counts requests by route and status; turns anything unhandled into the JSON error shape.

    Plain ASGI (not BaseHTTPMiddleware), so that the endpoint still sees the
    client's disconnect while it waits for its render job.
    """

    def __init__(self, app: ASGIApp, metrics: Metrics, routes: list[Any]) -> None:
        self.app, self.metrics, self.routes = app, metrics, routes

    def _route_path(self, scope: Scope) -> str:
        """The route a request went to, or would have: one refused before routing (a
        body declared over the limit) is counted under the route it asked for."""
        route = scope.get("route")
        if route is not None:
            return str(route.path)
        for candidate in self.routes:
            match, _ = candidate.matches(scope)
            if match == Match.FULL and hasattr(candidate, "path"):
                return str(candidate.path)
        # Starlette's own routes (the docs, /openapi.json) leave only their endpoint.
        return str(scope.get("path")) if "endpoint" in scope else "unmatched"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = 500
        started = False

        async def observed(message: Message) -> None:
            nonlocal status, started
            if message["type"] == "http.response.start":
                status, started = int(message["status"]), True
                headers = list(message.get("headers", []))
                if not any(name.lower() == b"cache-control" for name, _ in headers):
                    # Renders, patterns and profiles change with the profile a PUT
                    # replaces; probes and errors are of the moment: nothing is kept.
                    headers.append((b"cache-control", b"no-store"))
                    message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, observed)
        except ClientDisconnect:  # gone while sending its body: no one to answer
            status = 499
        except asyncio.CancelledError:
            # uvicorn cancels the requests still open when the shutdown grace
            # (LENTIMUX_SHUTDOWN_GRACE_S) runs out; their clients hear so, not a bare 500.
            # The request ends here, answered: nothing above it waits for its result.
            if started:
                raise
            response = error_response("shutting_down", "the server is shutting down")
            status = response.status_code
            await response(scope, receive, observed)  # observed: its headers as every answer's
        except Exception as exc:  # mapped like every other error; never a bare 500 page
            if started:
                raise
            response = response_for(exc)
            status = response.status_code
            await response(scope, receive, observed)
        finally:
            path = self._route_path(scope)
            method = scope.get("method", "")
            # A client may send any word as a method: each would be a series of its own.
            method = method if method in HTTP_METHODS else "other"
            self.metrics.requests.labels(path, method, str(status)).inc()
            if status == 499:  # no answer went out, so no access line: one of ours instead
                log.info("%s %s: the client left before its answer (499)", method, path)


HTTP_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"})
"""The methods counted by name in the request metrics; any other is ``other``."""


class BodyLimit:
    """Refuses request bodies over ``limit`` bytes with 413, declared or streamed, and
    bodies that stop arriving (no byte for ``idle_s`` seconds) or are not whole
    ``total_s`` seconds after the app first asked for them with 408.

    Either ends the request's input; whatever the app then raises (it may arrive
    wrapped by other middleware), the answer is this 413 or 408, unless a
    response had already begun.
    """

    def __init__(self, app: ASGIApp, limit: int, idle_s: float, total_s: float) -> None:
        self.app, self.limit, self.idle_s, self.total_s = app, limit, idle_s, total_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        # The body is left unread: the connection cannot carry another request.
        closing = {"Connection": "close"}
        too_large = error_response("too_large", f"request body exceeds {self.limit} bytes", closing)
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await too_large(scope, receive, send)
            return
        stalled = error_response(
            "upload_stalled",
            f"no part of the request body came for {self.idle_s:g} s",
            closing,
        )
        too_slow = error_response(
            "upload_too_slow",
            f"the request body was not whole after {self.total_s:g} s",
            closing,
        )
        seen, refusal, body_done, started = 0, None, False, False
        deadline: float | None = None  # for the whole body, from the first read

        async def counted() -> Message:
            nonlocal seen, refusal, body_done, deadline
            if body_done:  # after the body only a disconnect comes, whenever it does
                return await receive()
            now = asyncio.get_running_loop().time()
            deadline = now + self.total_s if deadline is None else deadline
            overall = deadline - now < self.idle_s  # the whole body's time ends first
            try:
                async with asyncio.timeout(min(self.idle_s, max(deadline - now, 0.0))):
                    message = await receive()
            except TimeoutError:
                refusal = too_slow if overall else stalled
                raise ServiceError("upload_stalled", "the request body stopped") from None
            body_done = message["type"] != "http.request" or not message.get("more_body")
            seen += len(message.get("body", b""))
            if seen > self.limit:
                refusal = too_large
                raise ServiceError("too_large", f"request body exceeds {self.limit} bytes")
            return message

        async def tracked(message: Message) -> None:
            nonlocal started
            if refusal is not None and not started:
                return  # the app's answer to a body it could not read (FastAPI: 400): ours instead
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, tracked)
        except BaseException:
            if refusal is None or started:
                raise
            await refusal(scope, receive, send)
            return
        if refusal is not None and not started:
            await refusal(scope, receive, send)


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    settings = settings or ServerSettings()
    worker = RenderWorker(settings.queue_size, settings.device, settings.require_gpu)
    metrics = Metrics(worker)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await run_in_threadpool(worker.start)
        version = worker.gl_info.get("version", "")
        log.info("rendering on %s (OpenGL %s)", worker.gl_renderer, version)
        metrics.gl.info(
            {"renderer": worker.gl_renderer, "version": str(worker.gl_info.get("version", ""))}
        )
        try:
            yield
        finally:
            await run_in_threadpool(worker.stop, settings.request_timeout_s)

    app = FastAPI(
        title="lentimux",
        version=__version__,
        lifespan=lifespan,
        description="V+D frames to quilt atlases and woven lenticular panel images.",
        responses=ERROR_RESPONSES,
        # /v1/render/ is no route: a 404 in JSON, not a redirect built from the Host header.
        redirect_slashes=False,
    )
    app.state.settings, app.state.worker, app.state.metrics = settings, worker, metrics
    install_error_handlers(app)

    # The last added runs first: the counter sees every answer, the body limit's too.
    app.add_middleware(
        BodyLimit,
        limit=settings.max_upload_bytes,
        idle_s=settings.upload_idle_timeout_s,
        total_s=settings.upload_timeout_s,
    )
    routers = [
        _render_router(settings, worker),
        _profiles_router(settings),
        _patterns_router(settings, worker),
        _ops_router(worker, metrics),
    ]
    routes = [route for router in routers for route in router.routes]
    app.state.routes = routes  # for the 405 answer's Allow (server.errors)
    app.add_middleware(CountRequests, metrics=metrics, routes=routes)
    for router in routers:
        app.include_router(router)
    return app


BEARER = HTTPBearer(
    auto_error=False,  # _require_token decides, and only when the server has a token
    description="LENTIMUX_TOKEN, where the server is given one",
)
"""The bearer token, as the OpenAPI document describes it (on the routes that need it)."""


def _require_token(settings: ServerSettings, request: Request) -> None:
    if settings.token is None:
        return
    header = request.headers.get("authorization", "")
    scheme, _, supplied = header.partition(" ")
    if scheme.lower() != "bearer" or not secrets.compare_digest(
        supplied.encode(), settings.token.encode()
    ):
        raise ServiceError(
            "unauthorized", "a valid bearer token is required", {"WWW-Authenticate": "Bearer"}
        )


def _timed_out(timeout: float, since: float | None) -> ServiceError:
    what = "render" if since is None else "request (decoding and render)"
    return ServiceError("timeout", f"the {what} took longer than {timeout:g} s")


async def _await_job(
    request: Request,
    worker: RenderWorker,
    future: Future[Any],
    timeout: float,
    since: float | None = None,
) -> Any:
    """Wait for a render job; abandon it (dropped if queued, stopped at its next stage
    or pass if running) when the client leaves or the time is up: ``timeout`` seconds after
    ``since`` (``time.monotonic()``; default now)."""
    waiting = asyncio.wrap_future(future)
    deadline = (time.monotonic() if since is None else since) + timeout

    def let_go() -> None:
        worker.abandon(future)
        waiting.cancel()  # what the job ends with is no one's (no "never retrieved")

    try:
        while True:
            done, _ = await asyncio.wait({waiting}, timeout=0.2)
            if done:
                if future.cancelled():  # by the worker: the server is stopping
                    raise ServiceError("shutting_down", "the server is shutting down")
                return waiting.result()
            if await request.is_disconnected():
                let_go()
                raise ServiceError("client_gone", "the client disconnected")
            if time.monotonic() > deadline:
                let_go()
                raise _timed_out(timeout, since)
    except asyncio.CancelledError:  # the request itself was cancelled (a server shutting down)
        let_go()
        raise


RENDER_HEADERS: dict[str, dict[str, Any]] = {
    f"X-Lentimux-{name}": {"description": what, "schema": {"type": "string"}}
    for name, what in (
        ("Profile", "the profile rendered for"),
        ("Views", "views rendered"),
        ("Method", "the synthesis method"),
        ("Quilt", "the quilt's columns x rows"),
        ("Tile", "a quilt tile's width x height (px)"),
        ("Quilt-Suffix", "the quilt's file-name suffix (_qsCxRaA)"),
        ("GL-Renderer", "the GL renderer that drew it"),
        ("Upload-Ms", "time reading the request body"),
        ("Decode-Ms", "time decoding the images and checking the options"),
        ("Queue-Ms", "time waiting for the render worker"),
        ("Render-Ms", "time rendering"),
        ("Encode-Ms", "time encoding the answer"),
        ("Notes", "options that changed nothing, and other notes (only when there are some)"),
    )
} | {
    "Content-Disposition": {
        "description": "a file name for the answer: panel.png, or the quilt's atlas_qsCxRaA.tif",
        "schema": {"type": "string"},
    }
}
"""The headers of a render's answer, for the OpenAPI description."""

PATTERN_HEADERS: dict[str, dict[str, Any]] = {
    "X-Lentimux-Profile": RENDER_HEADERS["X-Lentimux-Profile"],
    "X-Lentimux-Notes": {
        "description": "views the lens never shows (only when there are some)",
        "schema": {"type": "string"},
    },
    "Content-Disposition": {
        "description": "a file name for the answer: pattern_KIND.png",
        "schema": {"type": "string"},
    },
}
"""The headers of a pattern's answer, for the OpenAPI description."""


PAIRS = {
    "quilt": "columns x rows, as 5x9",
    "grid": "mesh grid nodes, width x height, as 480x270",
    "view_size": "mrt render target, width x height px, as 960x540",
}
"""The render options that are pairs of numbers, sent as text."""


def _answer_fields(fields: dict[str, str]) -> tuple[str, str, int | None]:
    """A render's ``output``, ``format`` and ``bit_depth``, taken out of ``fields`` and
    checked (FORM_FIELDS: what the answer is)."""
    output = fields.pop("output", "panel")
    image_format = fields.pop("format", "png").lower()
    bit_depth = _bit_depth(fields.pop("bit_depth", None))
    if output not in OUTPUTS:
        raise OptionsError(f"output: {output!r} is not one of panel, atlas")
    if image_format in LOSSY_FORMATS:
        raise ServiceError(
            "lossy_format",
            f"format: {image_format} is lossy; lossy coding destroys the subpixel "
            "pattern of a panel image and the detail a weave needs from an atlas; "
            "use png, tiff or exr",
        )
    if image_format not in FORMATS:
        raise OptionsError(f"format: {image_format!r} is not one of png, tiff, exr")
    if image_format == "exr" and bit_depth == 8:
        raise OptionsError("bit_depth: EXR is written as 16-bit half or float, not 8")
    return output, image_format, bit_depth


def _form_options(fields: dict[str, str], known: Sequence[str]) -> RenderOptions:
    """The render options of a form's text fields, every one of them ``known`` to its
    route (a route's own fields, read already, are known too: told apart from a typo)."""
    if unknown := sorted(fields.keys() - set(known)):
        raise OptionsError(
            "; ".join(f"{name}: unknown setting{did_you_mean(name, known)}" for name in unknown)
        )
    values: dict[str, object] = dict(fields)
    for name in PAIRS.keys() & values.keys():
        values[name] = _pair(name, fields[name])
    for name in WHOLE_NUMBER_OPTIONS & values.keys():
        values[name] = _whole_number(name, fields[name])
    return parse_options(values)


def _render_form_schema() -> dict[str, Any]:
    """The render form as JSON schema: the input files, the answer's form and every
    render option (sent as text; pairs such as ``quilt`` as ``CxR``)."""
    properties: dict[str, Any] = {
        name: {"type": "string", "format": "binary", "description": what}
        for name, what in zip(
            INPUT_FIELDS,
            (
                "colour image (with depth)",
                "depth map (with color)",
                "2D+Z: colour and depth side by side, instead of color and depth",
                "Declipse: 2D+Z over a background 2D+Z, instead of color and depth",
            ),
            strict=True,
        )
    }
    properties["output"] = {"type": "string", "enum": list(OUTPUTS), "default": "panel"}
    properties["format"] = {"type": "string", "enum": list(MEDIA_TYPES), "default": "png"}
    properties["bit_depth"] = {"type": "integer", "enum": [8, 16]}
    for name, option in RenderOptions.model_json_schema()["properties"].items():
        # Unset (null) is leaving the field out of the form.
        kinds = [kind for kind in option.get("anyOf", [option]) if kind.get("type") != "null"]
        kind = {key: value for key, value in kinds[0].items() if key != "title"}
        if kind.get("type") == "array":
            kind = {"type": "string", "pattern": r"^\d+x\d+$", "description": PAIRS[name]}
        if option.get("default") is not None:
            kind["default"] = option["default"]
        properties[name] = kind
    return {"type": "object", "properties": properties}


def _budget_answer_schema() -> dict[str, Any]:
    """The budget's answer as JSON schema, for /docs and generated clients: the profile,
    DepthBudget's fields (renderer/budget.py says what each is) and its cone motions."""
    schema = TypeAdapter(DepthBudget).json_schema()
    moves = "panel pixels the {} content moves from the first view to the last"
    schema["properties"] = {
        "profile": {"type": "string", "description": "the profile measured for"},
        **schema["properties"],
        "cone_front": {"type": "number", "description": moves.format("nearest")},
        "cone_behind": {"type": "number", "description": moves.format("farthest")},
    }
    schema["required"] = list(schema["properties"])
    return schema


def _budget_form_schema() -> dict[str, Any]:
    """The budget form: the render form's input files and the options a budget reads."""
    render = _render_form_schema()["properties"]
    chosen = [*INPUT_FIELDS, *BUDGET_OPTIONS]
    return {"type": "object", "properties": {name: render[name] for name in chosen}}


REFUSED_BODY_READ_BYTES = 16 * 1024 * 1024
REFUSED_BODY_READ_S = 5.0


async def _discard_body(request: Request) -> None:
    """Read and drop a refused request's body, up to REFUSED_BODY_READ_BYTES in
    REFUSED_BODY_READ_S seconds, before the answer closes the connection.

    Closing a socket with bytes of the body still unread makes the kernel reset the
    connection, and a client that sends its whole body before it reads (httpx does)
    then sees the reset, not the 503 and its Retry-After. A client that asked to be
    told first (``Expect: 100-continue``, as curl does) is told no and sends nothing.
    Larger or slower bodies are left: the connection closes under them.
    """
    if request.headers.get("expect", "").lower() == "100-continue":
        return  # it waits to be told to send: reading would tell it to (uvicorn's 100)
    seen = 0
    with contextlib.suppress(TimeoutError, ClientDisconnect, ServiceError):
        async with asyncio.timeout(REFUSED_BODY_READ_S):
            async for chunk in request.stream():
                seen += len(chunk)
                if seen > REFUSED_BODY_READ_BYTES:
                    break


def _render_router(settings: ServerSettings, worker: RenderWorker) -> APIRouter:
    router = APIRouter(tags=["render"])
    # Two pictures at the pixel limit at once (one request's colour and depth): a
    # burst of such uploads decodes in turn, while frames of panel size share it freely.
    decoding = DecodeBudget(2 * settings.max_pixels)

    @router.post(
        "/v1/render",
        summary="Render a V+D frame into a woven panel image or a quilt atlas",
        response_class=Response,
        dependencies=[Depends(BEARER)] if settings.token_for_render else [],
        responses={
            200: {
                "content": {t: {} for t in MEDIA_TYPES.values()},
                "description": "The panel image or the quilt",
                "headers": RENDER_HEADERS,
            }
        },
        # The form is read by _read_form (limits, fields twice, files closed), so
        # FastAPI does not see it: described here, for /docs and generated clients.
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {"multipart/form-data": {"schema": _render_form_schema()}},
            }
        },
    )
    async def render(request: Request) -> Response:
        """Multipart fields: files ``color`` + ``depth``, ``packed`` (2D+Z side by side) or
        ``declipse`` (2D+Z over background 2D+Z);
        text fields ``output`` (panel|atlas), ``format`` (png|tiff|exr), ``bit_depth`` (8|16)
        and the render options of ``lentimux render`` (``profile``, ``views``, ``method``,
        ``depth_kind``, ``disparity``, ``convergence``, ``near``, ``far``, ``depth_unknown``,
        ``disparity_scale``, ``depth_channel``, ``quilt`` as ``CxR``, ``grid`` as ``WxH``,
        ``views_per_pass``, ``view_size`` as ``WxH``, ``mesh_draw``, ``holes``, ``depth_edges``, ``prefilter``,
        ``color_encoding``, ``packed_halves``)."""
        async with admitted(request, "render options") as place:
            return await _render(request, place)

    @asynccontextmanager
    async def admitted(request: Request, options: str) -> AsyncIterator[Reservation]:
        """A request for the render worker, let in: its token where renders need one, no
        query parameter (``options`` are form fields), and a place in the queue held
        before the upload is read and decoded, not after; given back on the way out
        unless a job took it (refused, or gone, before)."""
        if settings.token_for_render:  # a budget too: it decodes uploads, as a render does
            _require_token(settings, request)
        if request.query_params:
            raise OptionsError(
                f"unknown query parameter(s) {', '.join(sorted(request.query_params))}: "
                f"{options} are form fields",
            )
        try:
            place = worker.reserve()
        except QueueFull:
            await _discard_body(request)
            raise ServiceError(  # closed: a large body may be left unread
                "queue_full",
                "the render queue is full; retry shortly",
                {"Connection": "close"},
            ) from None
        try:
            yield place
        finally:
            place.release()

    async def decode_upload(
        files: dict[str, bytes], options: RenderOptions, profile: Profile, timed_from: float
    ) -> LoadedFrame:
        """The uploaded frame, decoded within the decode budget and the request's time."""
        return await run_in_threadpool(
            decode_frame,
            files,
            options.depth_spec(profile),
            options.depth_channel,
            settings.max_pixels,
            decoding,
            options.packed_halves,
            timed_from + settings.request_timeout_s,
        )

    async def _render(request: Request, place: Reservation) -> Response:
        started = time.perf_counter()
        files, fields = await _read_form(request)
        received = time.perf_counter()
        timed_from = time.monotonic()  # LENTIMUX_REQUEST_TIMEOUT_S: decoding counts too
        output, image_format, bit_depth = _answer_fields(fields)
        options = _form_options(fields, RENDER_FORM_FIELDS)
        # Over HTTP a profile is a name, never a path on the server.
        profile = await run_in_threadpool(_named_profile, settings, options.profile)
        unused = options.without_effect(profile)  # what no method reads costs nothing
        _check_render_size(
            profile,
            settings.max_panel_pixels,
            None if "grid" in unused else options.grid,
            None if "view_size" in unused else options.view_size,
            options.views or profile.views.count,
        )
        loaded = await decode_upload(files, options, profile, timed_from)
        field = next(name for name in ("color", "packed", "declipse") if name in files)
        check_texture_limit(loaded.frame, worker.gl_info.get("max_texture_size"), field)
        synthesis = options.synthesis(profile, loaded)
        options.check_render(synthesis, loaded.frame, atlas=output == "atlas")
        layout = options.layout(profile, synthesis, loaded.frame)
        # Into a format of the other encoding, rendered in float and quantised only once
        # recoded: 8-bit codes of linear light band in the shadows once made sRGB.
        recoding = is_srgb(synthesis.color_encoding, loaded.frame.color.dtype) != stores_srgb(
            f"x{EXTENSIONS[image_format]}", bit_depth
        )
        render_bits = 32 if recoding else bit_depth
        decoded = time.perf_counter()

        def job(renderer: Renderer) -> tuple[Any, float]:
            begin = time.perf_counter()
            result = renderer.render(
                loaded.frame,
                profile,
                synthesis,
                panel=output == "panel",
                atlas=output == "atlas",
                layout=layout,
                bit_depth=render_bits,
                timed=False,
            )
            return result, time.perf_counter() - begin

        if time.monotonic() > timed_from + settings.request_timeout_s:  # spent decoding
            raise _timed_out(settings.request_timeout_s, timed_from)
        result, render_seconds = await _await_job(
            request, worker, worker.submit(job, place), settings.request_timeout_s, timed_from
        )
        rendered = time.perf_counter()
        image = result.panel if output == "panel" else result.atlas
        body = await run_in_threadpool(encode, image, image_format, bit_depth, result.srgb)
        finished = time.perf_counter()
        quilt = result.layout
        headers = {
            "X-Lentimux-Profile": profile.name,
            "X-Lentimux-Views": str(synthesis.views),
            "X-Lentimux-Method": synthesis.method,
        }
        # A name to save the answer under (curl -OJ): a quilt's carries its layout, as
        # `render --atlas` names its file and Looking Glass software reads it.
        stem = f"atlas{quilt.suffix}" if output == "atlas" else "panel"
        headers["Content-Disposition"] = f'inline; filename="{stem}{EXTENSIONS[image_format]}"'
        if synthesis.method not in PANEL_ONLY_METHODS:  # direct draws no quilt to describe
            headers["X-Lentimux-Quilt"] = f"{quilt.columns}x{quilt.rows}"
            headers["X-Lentimux-Tile"] = f"{quilt.tile_width}x{quilt.tile_height}"
            headers["X-Lentimux-Quilt-Suffix"] = quilt.suffix
        headers |= {
            "X-Lentimux-GL-Renderer": worker.gl_renderer,
            "X-Lentimux-Upload-Ms": f"{(received - started) * 1000:.1f}",
            "X-Lentimux-Decode-Ms": f"{(decoded - received) * 1000:.1f}",
            "X-Lentimux-Render-Ms": f"{render_seconds * 1000:.1f}",
            "X-Lentimux-Queue-Ms": f"{(rendered - decoded - render_seconds) * 1000:.1f}",
            "X-Lentimux-Encode-Ms": f"{(finished - rendered) * 1000:.1f}",
        }
        header_note = options.header_note(loaded, synthesis, profile)
        aspect_note = panel_aspect_note(loaded.frame, profile) if output == "panel" else None
        # numpy over the lens's phases, once per lens: off the event loop.
        layout_notes = await run_in_threadpool(options.layout_notes, profile, output == "panel")
        notes = [
            *options.unused(profile),
            *layout_notes,
            *options.input_notes("packed" in files or "declipse" in files),
            *options.frame_notes(loaded),
            *([header_note] if header_note else []),
            *([aspect_note] if aspect_note else []),
        ]
        if notes:  # what the CLI prints as `note:` lines, naming form fields, not flags
            headers["X-Lentimux-Notes"] = "; ".join(flags_as_fields(note) for note in notes)
        return Response(body, media_type=MEDIA_TYPES[image_format], headers=headers)

    @router.post(
        "/v1/budget",
        summary="The depth budget of a V+D frame on a profile's panel (lentimux budget --json)",
        dependencies=[Depends(BEARER)] if settings.token_for_render else [],
        responses={
            200: {
                "description": "The figures of renderer.budget.DepthBudget, and the profile",
                "content": {"application/json": {"schema": _budget_answer_schema()}},
                "headers": {"X-Lentimux-Notes": RENDER_HEADERS["X-Lentimux-Notes"]},
            }
        },
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {"multipart/form-data": {"schema": _budget_form_schema()}},
            }
        },
    )
    async def budget(request: Request, response: Response) -> dict[str, Any]:
        """Multipart fields: the frame as for ``/v1/render`` (``color`` + ``depth``,
        ``packed`` or ``declipse``) and the render options that decide what the views
        show (``profile``, ``views``, ``depth_kind``, ``disparity``, ``convergence``,
        ``near``, ``far``, ``depth_unknown``, ``disparity_scale``, ``depth_channel``,
        ``depth_edges``, ``color_encoding``, ``packed_halves``); a render's other
        fields are checked and noted as without effect, so that one form serves both.
        Nothing is drawn: the answer is measured on the depth map, a job of the render
        worker's like a render (a place in its queue, its time limit), as aligning the
        depth edges of a large frame takes seconds."""
        async with admitted(request, "the budget's options") as place:
            return await _budget(request, response, place)

    async def _budget(request: Request, response: Response, place: Reservation) -> dict[str, Any]:
        files, fields = await _read_form(request)
        timed_from = time.monotonic()
        # A render's form is a budget's form too: the render options a budget does not
        # read are checked as for a render, and told as without effect (as are output,
        # format and bit_depth, which only a render's answer has).
        not_read = [name for name in fields if name not in BUDGET_OPTIONS]
        _answer_fields(fields)
        options = _form_options(fields, RENDER_FORM_FIELDS)
        profile = await run_in_threadpool(_named_profile, settings, options.profile)
        loaded = await decode_upload(files, options, profile, timed_from)
        synthesis = options.synthesis(profile, loaded)
        if time.monotonic() > timed_from + settings.request_timeout_s:  # spent decoding
            raise _timed_out(settings.request_timeout_s, timed_from)
        job = worker.submit(lambda _: frame_budget(loaded.frame, synthesis, profile), place)
        found = await _await_job(request, worker, job, settings.request_timeout_s, timed_from)
        header_note = options.header_note(loaded, synthesis, profile)
        notes = [
            *(f"{name} has no effect on a depth budget" for name in not_read),
            *options.unused(profile, told=not_read),
            *([lens_note] if (lens_note := options.lens_note(profile)) else []),
            *options.input_notes("packed" in files or "declipse" in files),
            *options.frame_notes(loaded),
            *([header_note] if header_note else []),
        ]
        if notes:
            response.headers["X-Lentimux-Notes"] = "; ".join(flags_as_fields(n) for n in notes)
        return {"profile": profile.name, **found.as_dict()}

    return router


def _check_render_size(
    profile: Profile,
    max_pixels: int,
    grid: tuple[int, int] | None = None,
    view_size: tuple[int, int] | None = None,
    views: int = 1,
) -> None:
    """413 for work the panel limit rules out: a panel (and so its quilt), a mesh grid,
    or mrt's render targets (every view at ``view_size``).

    Checked before the job is queued: a client-made 16384x16384 profile would
    otherwise hold the worker for a minute and end in GL_OUT_OF_MEMORY."""
    width, height = profile.panel.width, profile.panel.height
    if width * height > max_pixels:
        raise ServiceError(
            "too_large",
            f"profile {profile.name}: panel {width}x{height} exceeds the limit of "
            f"{max_pixels} pixels",
        )
    if grid is not None and grid[0] * grid[1] > max_pixels:
        raise ServiceError(
            "too_large",
            f"grid: {grid[0]}x{grid[1]} exceeds the limit of {max_pixels} nodes",
        )
    if view_size is not None and views * view_size[0] * view_size[1] > max_pixels:
        raise ServiceError(
            "too_large",
            f"view_size: {views} view{'s' if views != 1 else ''} of {view_size[0]}x{view_size[1]} "
            f"exceed{'s' if views == 1 else ''} the limit of "
            f"{max_pixels} pixels",
        )


def _link_out_problem(settings: ServerSettings, path: Path) -> str | None:
    """Why the server does not serve the user profile file at ``path``: a link to a
    file outside the profiles folder (its errors would quote that file to anyone)."""
    folder = settings.profiles_dir.resolve()
    if path.parent.resolve() != folder or path.resolve().is_relative_to(folder):
        return None  # a shipped profile, or a file (or link) of the folder's own
    return f"{path.name}: a link to a file outside the profiles folder; not served"


def _named_profile(settings: ServerSettings, name: str) -> Profile:
    """The profile a client named: by name only, never a path on the server, its
    errors naming the file but not the folder the server keeps it in."""
    _profile_name(name)
    # The user file of that name, where there is one and no shipped profile wins over it:
    # looked at alone, not found by listing the folder, on every render.
    path = settings.profiles_dir / f"{name}.toml"
    problem = None if is_shipped(name) else _link_out_problem(settings, path)
    if problem is not None:
        raise ProfileError(problem)
    try:
        return load_profile(name, settings.profiles_dir, names_only=True)
    except ProfileError as exc:
        kept = str(settings.profiles_dir / f"{name}.toml")
        told = str(exc).replace(kept, f"{name}.toml")
        raise type(exc)(told.replace("`lentimux profiles`", "GET /v1/profiles")) from None


def _json_object(raw: bytes, content_type: str) -> dict[str, Any]:
    """A request body that must be one JSON object."""
    required = "body: a JSON object is required (Content-Type: application/json)"
    media_type = content_type.split(";")[0].strip().lower()
    if not (
        media_type == "application/json" or re.fullmatch(r"application/[\w.+-]+\+json", media_type)
    ):
        raise ServiceError("invalid_request", required)
    try:
        body = loads_json(raw)  # as strict as a TOML file: no key twice
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ServiceError("invalid_request", f"body: not valid JSON ({reason})") from None
    if not isinstance(body, dict):
        raise ServiceError("invalid_request", required)
    return body


def _check_query(request: Request, allowed: set[str]) -> None:
    """Refuse query parameters the route does not read (a typo such as ``view`` for
    ``views`` would go unseen) or that are given twice (which one counts?), as a
    render refuses its form fields."""
    names = [key for key, _ in request.query_params.multi_items()]
    unknown = sorted(set(names) - allowed)
    if unknown:
        raise OptionsError(f"unknown query parameter(s) {', '.join(unknown)}")
    twice = sorted({key for key in names if names.count(key) > 1})
    if twice:
        raise OptionsError(f"query parameter(s) given twice: {', '.join(twice)}")


PROFILE_BODY_LIMIT = 1024 * 1024
"""Largest profile or visual.json body: a profile is a few hundred bytes, and every
profile stored is sent whole by each listing."""


async def _profile_body(request: Request) -> bytes:
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > PROFILE_BODY_LIMIT:
            raise ServiceError(
                "too_large", f"body: a profile is at most {PROFILE_BODY_LIMIT} bytes"
            )
    return bytes(body)


def _refuse_new_name(name: str, profiles_dir: Path) -> None:
    """A name no new profile may take: a command word of ``lentimux profiles`` (400),
    or a case twin of one stored (409)."""
    word = command_word_problem(name)
    if word is not None:
        raise ServiceError("bad_name", f"profile: {word}; choose another name")
    problem = case_twin_problem(name, profiles_dir)
    if problem is not None:
        raise ServiceError("profile_exists", f"{name}: {problem}; choose another name")


def _no_query(request: Request) -> None:
    """For the profile routes that read no query parameter: ``DELETE ...?replace=1``
    or a typo must not pass unseen (a delete would be done by then)."""
    _check_query(request, set())


def _profile_name(name: str) -> str:
    """A profile named by a client: a name, never a path on the server."""
    if not is_profile_name(name):
        raise ServiceError(
            "bad_name", f"profile: {name!r} is not a profile name ({PROFILE_NAME_RULE})"
        )
    return name


async def _read_form(request: Request) -> tuple[dict[str, bytes], dict[str, str]]:
    content_type = request.headers.get("content-type", "")
    if content_type.split(";")[0].strip().lower() != "multipart/form-data":  # any case (RFC 9110)
        raise ServiceError("unsupported_media_type", "send multipart/form-data")
    # The parser takes a body that stops before its closing delimiter for one with
    # fewer fields: watch for the delimiter as the body streams by (an epilogue
    # may follow it; it cannot occur inside a part).
    _, params = parse_options_header(content_type)
    closing = b"\r\n--" + params.get(b"boundary", b"") + b"--"
    # The last bytes, for a delimiter split between two chunks; a line break to begin
    # with, for a body that is the closing delimiter alone (a form without parts).
    seen = bytearray(b"\r\n")
    closed = False

    async def receive() -> Message:
        nonlocal closed
        message = await request.receive()
        seen.extend(message.get("body", b""))
        closed = closed or closing in seen
        del seen[: -len(closing)]
        return message

    try:
        form = await Request(request.scope, receive).form(
            max_files=len(INPUT_FIELDS), max_fields=64
        )
    except MultiPartException as exc:  # outside an app: the parser's own error
        raise ServiceError("bad_request", f"malformed multipart body: {exc.message}") from None
    except StarletteHTTPException as exc:  # in an app, Starlette hands it over as a 400
        if exc.status_code != 400:
            raise
        raise ServiceError("bad_request", f"malformed multipart body: {exc.detail}") from None
    if not closed:
        await form.close()
        raise ServiceError(
            "bad_request", "malformed multipart body: cut short (no closing boundary)"
        )
    files: dict[str, bytes] = {}
    fields: dict[str, str] = {}
    try:
        for name, value in form.multi_items():
            if name in files or name in fields:
                # As a query parameter twice: which one counts? An input twice is bad input.
                twice = InputError if name in INPUT_FIELDS else OptionsError
                raise twice(f"{name}: given more than once")
            if isinstance(value, UploadFile):
                if name not in INPUT_FIELDS:
                    hint = did_you_mean(name, INPUT_FIELDS)
                    raise OptionsError(f"{name}: unexpected file field{hint}")
                files[name] = await value.read()
            elif name in INPUT_FIELDS:
                raise InputError(f"{name}: expected a file upload")
            elif not value.strip():
                # One rule for every field: an empty one is a mistake (a form's blank
                # input), never a way to ask for the default.
                raise OptionsError(f"{name}: empty; leave the field out for its default")
            else:
                fields[name] = value
    finally:
        await form.close()  # the spooled upload files, refused or not
    return files, fields


def _bit_depth(raw: str | None) -> int | None:
    if raw is None:
        return None
    if raw not in ("8", "16"):
        raise OptionsError(f"bit_depth: {raw!r} is not 8 or 16")
    return int(raw)


WHOLE_NUMBER_OPTIONS = {
    name
    for name, field in RenderOptions.model_fields.items()
    if field.annotation in (int, int | None)
}
"""Render options that are whole numbers: read from the form as the CLI reads the flag."""


def _whole_number(name: str, raw: str) -> int:
    """A form field as ``int()`` reads it, as the command line does: pydantic, given the
    text, takes ``9.0`` for 9 where ``--views 9.0`` is refused."""
    if not re.fullmatch(r"\s*[+-]?[0-9]+\s*", raw):  # int() takes "1_0" and other digits too
        raise OptionsError(f"{name}: {raw!r} is not a whole number")
    return int(raw)


def _pair(name: str, raw: str) -> tuple[int, int]:
    try:
        first, second = (int(part) for part in raw.lower().split("x"))
    except ValueError:
        form = "COLUMNSxROWS, e.g. 5x5" if name == "quilt" else "WIDTHxHEIGHT, e.g. 480x270"
        raise OptionsError(f"{name}: {raw!r} is not {form}") from None
    return first, second


def _profiles_router(settings: ServerSettings) -> APIRouter:
    router = APIRouter(prefix="/v1/profiles", tags=["profiles"])
    reads_no_query = [Depends(_no_query)]
    shipped = configs_dir()
    # Looking whether a profile is there and storing it are one step: two writes of
    # one name at once would both answer 201, or both pass an import's 409.
    storing = asyncio.Lock()

    def describe(profile: Profile, path: Path) -> dict[str, Any]:
        source = "shipped" if path.parent.resolve() == shipped.resolve() else "user"
        return {"source": source, **profile.model_dump()}

    def require_write(request: Request) -> None:
        _require_token(settings, request)

    # BEARER only describes the token in the OpenAPI document: where the server has none,
    # generated clients are not told to send one.
    guarded = [Depends(require_write), *([Depends(BEARER)] if settings.token else [])]

    @router.get("", summary="List shipped and user profiles", dependencies=reads_no_query)
    def list_profiles() -> list[dict[str, Any]]:
        """Every profile; a user file that does not load is listed with its error, not
        served, so that one bad file neither hides the others nor fails the list."""
        listed = []
        for name, path in available_profiles(settings.profiles_dir).items():
            problem = _link_out_problem(settings, path)
            if problem is not None:
                listed.append({"name": name, "source": "user", "error": problem})
                continue
            try:
                listed.append(describe(load_profile(path), path))
            except ProfileError as exc:
                reason = str(exc).replace(str(path), path.name)
                listed.append({"name": name, "source": "user", "error": reason})
        # A user file named as a shipped profile is never used: said, as the CLI says it.
        for path in shadowing_files(settings.profiles_dir):
            reason = f"{path.name}: not used: {path.stem} is a shipped profile (rename the file)"
            listed.append({"name": path.stem, "source": "user", "error": reason})
        return listed

    @router.get("/{name}", summary="One profile", dependencies=reads_no_query)
    def get_profile(name: str) -> dict[str, Any]:
        profile = _named_profile(settings, name)
        path = available_profiles(settings.profiles_dir).get(name)
        return describe(profile, path or Path())

    @router.put(
        "/{name}",
        summary="Create or replace a user profile",
        dependencies=[*guarded, *reads_no_query],
        responses={201: {"description": "Created (200: replaced)"}},
        # The body is read here, after the token: FastAPI would decode it before.
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {"application/json": {"schema": {"type": "object"}}},
            }
        },
    )
    async def put_profile(name: str, request: Request, response: Response) -> dict[str, Any]:
        _profile_name(name)
        body = _json_object(await _profile_body(request), request.headers.get("content-type", ""))
        if is_shipped(name):
            raise ServiceError("shipped_profile", f"{name}: shipped profiles cannot be overwritten")
        if body.get("name", name) != name:
            raise ServiceError(
                "invalid_profile", f"name: {body['name']!r} differs from the URL's {name!r}"
            )
        body.pop("source", None)
        check_sets_something(body, f"profile {name}")  # a ProfileError: 422 invalid_profile
        profile = parse_profile({**body, "name": name}, f"profile {name}")
        _check_render_size(profile, settings.max_panel_pixels)  # one it could never render
        target = settings.profiles_dir / f"{name}.toml"
        async with storing:
            _refuse_new_name(name, settings.profiles_dir)
            existed = target.exists()
            await run_in_threadpool(_store, target, profile)
        response.status_code = 200 if existed else 201
        return describe(profile, target)

    @router.post(
        "/{name}/from-visual-json",
        status_code=201,
        summary="Create a user profile from a Looking Glass visual.json calibration",
        dependencies=guarded,
        responses={200: {"description": "Replaced (with replace=true)"}},
        # Read by the route as it is, whatever its content type (see below).
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "application/json": {"schema": {"type": "object"}},
                    "*/*": {"schema": {"type": "string", "format": "binary"}},
                },
            }
        },
    )
    async def import_visual_json(
        name: str,
        request: Request,
        response: Response,
        views: Annotated[int | None, Query(ge=1, le=MAX_VIEWS)] = None,
        replace: bool = False,
    ) -> dict[str, Any]:
        """The body is the visual.json file as it is, whatever its content type says
        (``curl --data-binary @visual.json`` sends it as a form). ``replace`` to
        overwrite a user profile of that name (200, as a PUT that replaces; 201 new)."""
        _check_query(request, {"views", "replace"})
        if "views" in request.query_params:  # read as --views reads it: 9.0 is no count
            _whole_number("views", request.query_params["views"])
        _profile_name(name)
        if is_shipped(name):
            raise ServiceError("shipped_profile", f"{name}: shipped profiles cannot be overwritten")
        raw = await _profile_body(request)
        if not raw.strip():
            raise ServiceError("invalid_request", "body: a JSON object is required")
        content_type = request.headers.get("content-type", "").lower()
        if content_type.startswith("multipart/"):
            raise ServiceError(
                "invalid_request",
                "body: send the visual.json file as it is (curl --data-binary @visual.json), "
                "not as a form upload (-F)",
            )
        try:
            text = raw.decode("utf-8-sig")  # a BOM, as Windows editors write
        except UnicodeDecodeError:
            raise ServiceError("invalid_request", "body: not UTF-8 text") from None
        calibration = parse_visual_json(text, "visual.json")
        profile = profile_from_calibration(calibration, name, views)
        _check_render_size(profile, settings.max_panel_pixels)
        target = settings.profiles_dir / f"{name}.toml"
        async with storing:
            _refuse_new_name(name, settings.profiles_dir)
            existed = target.exists()
            if existed and not replace:
                raise ServiceError(
                    "profile_exists",
                    f"{name}: a user profile of that name exists; ?replace=true",
                )
            await run_in_threadpool(_store, target, profile)
        response.status_code = 200 if existed else 201
        return describe(profile, target)

    @router.delete(
        "/{name}",
        status_code=204,
        summary="Delete a user profile",
        dependencies=[*guarded, *reads_no_query],
    )
    def delete_profile(name: str) -> Response:
        _profile_name(name)
        if is_shipped(name):
            raise ServiceError("shipped_profile", f"{name}: shipped profiles cannot be deleted")
        target = settings.profiles_dir / f"{name}.toml"
        gone = ServiceError("profile_not_found", f"no user profile {name!r}")
        if not target.is_file():
            raise gone
        try:
            target.unlink()
        except FileNotFoundError:  # another request deleted it first
            raise gone from None
        return Response(status_code=204)

    def _store(target: Path, profile: Profile) -> None:
        """Write a user profile; a folder that cannot take it is the server's fault (500)."""
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            if target.exists() and not target.is_file():
                raise IsADirectoryError(target)
            io.write_text(target, profile_to_toml(profile))
        except (OSError, InputError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not a file"
            if isinstance(exc, InputError):
                reason = str(exc).rsplit(": ", 1)[-1]
            raise ServiceError(
                "profile_storage",
                f"cannot store profile {profile.name} in the server's profile folder: {reason}",
            ) from None

    return router


def _patterns_router(settings: ServerSettings, worker: RenderWorker) -> APIRouter:
    router = APIRouter(tags=["patterns"])

    def render_token(request: Request) -> None:
        # A dependency, so that it runs before the query is validated: no 422 to a stranger.
        if settings.token_for_render:  # it renders, like /v1/render
            _require_token(settings, request)

    @router.get(
        "/v1/patterns/{kind}",
        summary="A woven calibration pattern (views, single, sweep, ramp) for a profile, as PNG",
        response_class=Response,
        responses={200: {"content": {"image/png": {}}, "headers": PATTERN_HEADERS}},
        dependencies=[
            Depends(render_token),
            *([Depends(BEARER)] if settings.token and settings.token_for_render else []),
        ],
    )
    async def pattern(
        request: Request,
        # Described, and checked below in the CLI's words (an unknown kind is a 404).
        kind: Annotated[str, PathParameter(json_schema_extra={"enum": list(PATTERNS)})],
        profile: str = "default",
        view: int | None = None,
        views: Annotated[
            int | None, Query(json_schema_extra={"minimum": 1, "maximum": MAX_VIEWS})
        ] = None,
    ) -> Response:
        """``views``: the number of views the pattern is woven for (as ``--views``;
        default the profile's); notes, as the CLI's, in ``X-Lentimux-Notes``."""
        if kind not in PATTERNS:
            raise ServiceError("not_found", f"no pattern {kind!r} (one of {', '.join(PATTERNS)})")
        _check_query(request, {"profile", "view", "views"})
        for name in ("view", "views"):  # read as --view reads it: 3.0 is no view
            if name in request.query_params:
                _whole_number(name, request.query_params[name])
        if view is not None and kind != "single":
            raise OptionsError(f"view: only the single pattern lights one view, not {kind}")
        if views is not None and not 1 <= views <= MAX_VIEWS:  # in the CLI's words
            raise OptionsError(f"views: {views} is out of range 1..{MAX_VIEWS}")
        # A profile name, never a path on the server.
        chosen = await run_in_threadpool(_named_profile, settings, profile)
        count = views if views is not None else chosen.views.count
        _check_render_size(chosen, settings.max_panel_pixels)
        layout = panel_layout(chosen, count, chosen.panel.width / chosen.panel.height)
        try:  # off the event loop: a large panel's views take a while to draw
            tiles = await run_in_threadpool(
                pattern_views, kind, count, layout.tile_width, layout.tile_height, view
            )
        except InputError as exc:  # the view asked for: a query parameter
            raise OptionsError(str(exc)) from None
        notes = [await run_in_threadpool(lens_shows_note, chosen, count, "drawn")]
        if kind == "single" and view is not None:
            notes.append(await run_in_threadpool(unshown_view_note, chosen, count, view))
        chosen = chosen.with_views(count)

        def job(renderer: Renderer) -> Any:
            renderer.load_atlas(compose(tiles, layout), layout)
            renderer.weave(chosen, layout, 8)
            return renderer.read("panel")

        panel = await _await_job(request, worker, worker.submit(job), settings.request_timeout_s)
        body = await run_in_threadpool(encode, panel, "png", 8)
        headers = {
            "X-Lentimux-Profile": chosen.name,
            "Content-Disposition": f'inline; filename="pattern_{kind}.png"',
        }
        told = [note for note in notes if note is not None]
        if told:
            headers["X-Lentimux-Notes"] = "; ".join(told)
        return Response(body, media_type="image/png", headers=headers)

    return router


def _ops_router(worker: RenderWorker, metrics: Metrics) -> APIRouter:
    router = APIRouter(tags=["ops"])

    @router.get("/healthz", summary="The process is up")
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @router.get("/readyz", summary="The GL context is up and the queue has room")
    async def readyz() -> Response:
        if not worker.alive:
            return error_response("not_ready", "the render worker is not running")
        if worker.saturated:
            return error_response("queue_full", "the render queue is full")
        return JSONResponse({"status": "ready", "gl_renderer": worker.gl_renderer})

    # HEAD as well (load balancers and probes often ask with it): the same status,
    # no body. Kept out of the schema, where it would repeat the GET.
    @router.head("/healthz", include_in_schema=False)
    async def healthz_head() -> Response:
        return Response(media_type="application/json")

    @router.head("/readyz", include_in_schema=False)
    async def readyz_head() -> Response:
        answer = await readyz()
        headers = {k: v for k, v in answer.headers.items() if k.lower() == "retry-after"}
        return Response(
            status_code=answer.status_code, headers=headers, media_type="application/json"
        )

    @router.get(
        "/metrics",
        summary="Prometheus metrics",
        response_class=Response,
        responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format"}},
    )
    def prometheus() -> Response:
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    @router.head("/metrics", include_in_schema=False)
    def prometheus_head() -> Response:
        return Response(media_type=CONTENT_TYPE_LATEST)

    return router
