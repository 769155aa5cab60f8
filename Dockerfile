# Production image of topp-service. Its steps mirror .ci/run: a virtualenv and `pip install .`.
# The image writes only to /tmp, so it runs with a read-only root filesystem and a tmpfs:
#   docker build -t topp-service . && docker run --read-only --tmpfs /tmp -p 8000:8000 topp-service
FROM python:3.11-slim

# libgomp1: Pinocchio's wheel links OpenMP (ImportError: libgomp.so.1 without it). Every other system
# library the wheels load (libstdc++6, libgcc-s1, zlib1g, libc6; listed with ldd and /proc/PID/maps
# of a warmed worker) is in python:3.11-slim.
RUN apt-get update && apt-get install -y --no-install-recommends libgomp1 && rm -rf /var/lib/apt/lists/*

# Caches that matplotlib (imported by toppra) and others write go to /tmp.
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MPLBACKEND=Agg HOME=/tmp \
    MPLCONFIGDIR=/tmp/matplotlib XDG_CACHE_HOME=/tmp/.cache XDG_CONFIG_HOME=/tmp/.config
RUN useradd --uid 10001 --user-group --no-create-home --home-dir /tmp topp
WORKDIR /app
COPY pyproject.toml README.md ./
COPY core ./core
COPY schemas ./schemas
COPY service ./service
# One layer: install, then drop what the service never loads (C++ headers, CMake files, static
# libraries, example-robot-data's meshes; its URDFs stay) and hard-link the identical copies of each
# shared library that wheels carry (libfoo.so, libfoo.so.3, libfoo.so.3.7). site-packages 1.5 GB -> 0.62 GB.
# gcc builds core/topp/_stagewise.c and core/_dynamics.c (TOPP-RA's compiled passes, the torques
# between grid points) and leaves with its dependencies in the same layer; without it the install
# goes on and the service uses toppra's slower solver wrapper and numpy.
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
 && python3 -m venv /opt/venv && /opt/venv/bin/pip install --no-cache-dir . \
 && SP="$(/opt/venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" \
 && rm -rf "$SP/cmeel.prefix/include" "$SP/casadi/include" "$SP/cmeel.prefix/share/cmake" \
           "$SP/cmeel.prefix/lib/cmake" "$SP/cmeel.prefix/share/doc" "$SP/cmeel.prefix/share/man" \
           build ./*.egg-info \
 && find "$SP/cmeel.prefix/share/example-robot-data" -type f ! -name '*.urdf' ! -name 'LICENSE*' -delete \
 && find "$SP/cmeel.prefix/share/example-robot-data" -depth -type d -empty -delete \
 && find "$SP" -type f -name '*.a' -delete \
 && find "$SP" -type f -name '*.so*' -exec sha256sum {} + | sort \
    | awk '$1 == prev { print keep, $2; next } { prev = $1; keep = $2 }' \
    | while read -r keep copy; do ln -f "$keep" "$copy"; done \
 && apt-get purge -y --auto-remove gcc libc6-dev && rm -rf /var/lib/apt/lists/* \
 && cd / && /opt/venv/bin/python -c "from core import robots; [robots.load_builtin(n) for n in robots.builtin_names()]" \
 && /opt/venv/bin/python -c "from core.topp import stagewise; assert stagewise.available(), 'passes not built'"

USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
  CMD ["/opt/venv/bin/python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
CMD ["/opt/venv/bin/topp-service", "serve", "--host", "0.0.0.0", "--port", "8000"]
