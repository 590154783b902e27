# Multi-stage build of the cpdmd service.
#
#   docker build -f docker/Dockerfile -t cpdmd .
#   docker run -p 8080:8080 -e CPDMD_TOKEN=change-me -v cpdmd-data:/data cpdmd
#
# The container listens on 0.0.0.0:8080, beyond loopback, so the binary REFUSES TO START without
# CPDMD_TOKEN: pass `-e CPDMD_TOKEN=...` to `docker run`. POST and DELETE then need
# `Authorization: Bearer <token>`; GETs stay open.

FROM rust:1.95-bookworm AS builder
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin cpdmd \
 && install -m 0755 target/release/cpdmd /usr/local/bin/cpdmd

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin cpdmd \
 && mkdir -p /data && chown cpdmd:cpdmd /data
COPY --from=builder /usr/local/bin/cpdmd /usr/local/bin/cpdmd
ENV CPDMD_ADDR=0.0.0.0:8080 \
    CPDMD_DATA=/data \
    RUST_LOG=info
VOLUME ["/data"]
EXPOSE 8080
USER cpdmd
HEALTHCHECK --interval=30s --timeout=5s CMD curl -fsS http://127.0.0.1:8080/api/health || exit 1
ENTRYPOINT ["/usr/local/bin/cpdmd"]
CMD ["serve"]
