# Production image of topp-service. Its steps mirror .ci/run: a virtualenv and `pip install .`.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MPLBACKEND=Agg
RUN useradd --create-home --uid 10001 topp
WORKDIR /app
COPY pyproject.toml README.md ./
COPY core ./core
COPY schemas ./schemas
COPY service ./service
RUN python3 -m venv /opt/venv && /opt/venv/bin/pip install --no-cache-dir .

USER topp
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
  CMD ["/opt/venv/bin/python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
CMD ["/opt/venv/bin/topp-service", "serve", "--host", "0.0.0.0", "--port", "8000"]
