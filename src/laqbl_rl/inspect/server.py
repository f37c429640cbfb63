"""The FastAPI app of the inspection page (:func:`create_app`); uvicorn serves it (``python -m laqbl_rl.inspect``).

==========================  ======================================================================================
route                       what
==========================  ======================================================================================
``GET /``                   the page (``static/index.html``, with ``static/app.js`` and ``static/style.css``)
``POST /api/connect``       take control: ``{"token": ...}``; 409 while another operator holds it. Send the token
                            back in the ``X-Operator-Token`` header of the calls below (a page that still holds
                            one may send it here too, to keep it)
``POST /api/disconnect``    give control back
``GET /api/state``          JSON: task, belief (``[{"formula", "weight"}]``), ``step``, ``max_steps``, ``return``,
                            ``done``, ``ended_by``, ``pending`` (the query waiting for an answer, or null),
                            ``answers`` of this episode, the ``options`` and their O, ``you_control``
``POST /api/answer``        ``{"query_id": int, "option": id}`` (ids: :mod:`laqbl_rl.inspect.options`)
``POST /api/next``          start the next episode (after one ended)
``GET /api/view.png``       the hand camera's current image (80x60)
``GET /api/query/{id}.png`` the image the pending query ``id`` was asked with
==========================  ======================================================================================

Every refusal is a 4xx with a JSON body ``{"error": message}`` and changes nothing: no or a wrong token (401 /
403), a second operator (409), an answer with no query pending or for another query (409), an unknown option
(422), a malformed body (422: not JSON, a missing or mistyped field, an extra field).
"""

from __future__ import annotations

import socket
import threading
import time
from contextlib import asynccontextmanager
from importlib import resources

from fastapi import FastAPI, Header, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, StrictInt, StrictStr
from starlette.exceptions import HTTPException as StarletteHTTPException

from .options import OPTION_IDS
from .session import InspectionSession, SessionError

__all__ = ["ThreadedServer", "create_app"]

TOKEN_HEADER = "X-Operator-Token"
_STATIC = resources.files("laqbl_rl.inspect") / "static"


class Answer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    query_id: StrictInt
    option: StrictStr


class Connect(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: StrictStr | None = None


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"error": message})


def create_app(session: InspectionSession) -> FastAPI:
    """The app; its lifespan starts the session's episodes and closes the session at shutdown."""

    @asynccontextmanager
    async def lifespan(app):
        session.start()
        try:
            yield
        finally:
            session.close()

    app = FastAPI(title="laqbl_rl pipe inspection", lifespan=lifespan, docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=str(_STATIC)), name="static")

    @app.exception_handler(SessionError)
    async def _session_error(request: Request, exc: SessionError):
        return _error(exc.status, exc.message)

    @app.exception_handler(RequestValidationError)
    async def _malformed(request: Request, exc: RequestValidationError):
        what = "; ".join(f"{'.'.join(str(x) for x in e.get('loc', ()))}: {e.get('msg')}" for e in exc.errors())
        expected = {"/api/answer": f'{{"query_id": <int>, "option": one of {list(OPTION_IDS)}}}',
                    "/api/connect": '{} or {"token": <str>}'}.get(request.url.path, "the documented JSON body")
        return _error(422, f"malformed request ({what}); expected a JSON body {expected}")

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException):
        return _error(exc.status_code, str(exc.detail))

    @app.get("/", response_class=HTMLResponse)
    def page():
        return HTMLResponse((_STATIC / "index.html").read_text())

    @app.post("/api/connect")
    def connect(body: Connect | None = None):
        return {"token": session.connect(None if body is None else body.token)}

    @app.post("/api/disconnect")
    def disconnect(token: str | None = Header(None, alias=TOKEN_HEADER)):
        session.disconnect(token)
        return {"released": True}

    @app.get("/api/state")
    def state(token: str | None = Header(None, alias=TOKEN_HEADER)):
        return session.state(token)

    @app.post("/api/answer")
    def answer(body: Answer, token: str | None = Header(None, alias=TOKEN_HEADER)):
        return {"accepted": session.answer(token, body.query_id, body.option)}

    @app.post("/api/next")
    def next_episode(token: str | None = Header(None, alias=TOKEN_HEADER)):
        session.next_episode(token)
        return {"started": True}

    @app.get("/api/view.png")
    def view():
        png = session.view_png()
        if png is None:
            raise SessionError(404, "no image yet: the first episode is starting")
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})

    @app.get("/api/query/{query_id}.png")
    def query_image(query_id: int):
        return Response(session.query_png(query_id), media_type="image/png", headers={"Cache-Control": "no-store"})

    return app


class ThreadedServer:
    """uvicorn serving ``app`` in a thread on a free port of ``host`` (tests, scripts): ``with
    ThreadedServer(app) as server: ... server.url ...``; leaving the block stops it (and the app's session)."""

    def __init__(self, app, host: str = "127.0.0.1"):
        import uvicorn

        self.sock = socket.socket()
        self.sock.bind((host, 0))
        self.url = f"http://{host}:{self.sock.getsockname()[1]}/"
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + 120
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("uvicorn did not start (see its log above)")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=60)
        self.sock.close()
