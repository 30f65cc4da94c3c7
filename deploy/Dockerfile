# The image the Kubernetes manifests run: the railsteer binary and the
# shard scripts. Build it from the repository's root:
#   docker build -f deploy/Dockerfile -t railsteer:latest .
FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p railsteer

FROM debian:bookworm-slim
COPY --from=build /src/target/release/railsteer /usr/local/bin/railsteer
COPY deploy/run-shard.sh deploy/merge.sh /opt/railsteer/
WORKDIR /runs
