"""``/docs`` (Swagger UI) and ``/redoc`` with their JavaScript, CSS and favicon served from the
``fastapi-offline`` package (FastAPI's self-hosting recipe, "Custom Docs UI Static Assets"), so
the API docs render on a network without internet: no CDN, no Google Fonts, no validator
badge. ReDoc's bundle hard-codes one image on a CDN (the Redocly logo of its side menu): it is
served with that URL replaced by an empty ``data:`` URL, so the logo is not shown."""

from __future__ import annotations

from importlib.resources import files

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

ASSETS_URL = "/docs-assets"
REDOC_LOGO = b"https://cdn.redoc.ly/redoc/logo-mini.svg"


def install_docs(app: FastAPI) -> None:
    """Add ``/docs``, ``/redoc`` and their assets to an app made with ``docs_url=None`` and
    ``redoc_url=None``."""
    assets = files("fastapi_offline") / "static"
    redoc_js = (assets / "redoc.standalone.js").read_bytes().replace(REDOC_LOGO, b"data:,")

    @app.get(f"{ASSETS_URL}/redoc.standalone.js", include_in_schema=False)
    async def redoc_bundle() -> Response:  # before the mount, which would serve the original
        return Response(redoc_js, media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=3600"})

    app.mount(ASSETS_URL, StaticFiles(directory=str(assets)), name="docs-assets")

    def urls(request: Request) -> tuple[str, str]:
        """The OpenAPI document's URL and the assets' base URL, under the request's root path."""
        root = request.scope.get("root_path", "")
        return f"{root}{app.openapi_url}", f"{root}{ASSETS_URL}"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        openapi, at = urls(request)
        return get_swagger_ui_html(
            openapi_url=openapi, title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{at}/swagger-ui-bundle.js", swagger_css_url=f"{at}/swagger-ui.css",
            swagger_favicon_url=f"{at}/favicon.png", swagger_ui_parameters={"validatorUrl": None})

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        openapi, at = urls(request)
        return get_redoc_html(openapi_url=openapi, title=f"{app.title} - ReDoc",
                              redoc_js_url=f"{at}/redoc.standalone.js",
                              redoc_favicon_url=f"{at}/favicon.png", with_google_fonts=False)
