"""``tlog serve``: the agronomists' web app over the summary database (an ASGI
app, FastAPI on uvicorn) and its offline page (static files, Leaflet vendored)."""
