# The sweep runner in an image, for k8s-indexed-job.yaml and other container schedulers.
# The build context is the repository root:
#   docker build -f scenarios/sweeps/Dockerfile -t tandem-scenarios .
#   docker run --rm -v "$PWD/sweep-out:/out" --user "$(id -u)" tandem-scenarios \
#     sweep scenarios/sweeps/push-sweep.toml --trials 8 --seed 1 --out /out/shard-0
# The examples name the sweep files relative to the WORKDIR, /opt/tandem, as they are in a
# checkout: scenarios/sweeps/push-sweep.toml (whose cases are in scenarios/cases/).

FROM rust:1.95-bookworm AS build
# The build happens at the path the runtime image keeps the scenarios in, so the cases folder
# compiled into the binary (what `tandem-scenarios list` reads by default) exists there too.
WORKDIR /opt/tandem
# The project links no system library: a crate asking pkg-config for one fails here, rather
# than building a binary that needs a library the slim image lacks.
ENV PKG_CONFIG=false CARGO_INCREMENTAL=0
# Only the workspace's sources, never a local target/ (docker reads a .dockerignore only at the
# context root, so one there listing target/ would also keep it from being sent at all).
# .git is copied for the commit the runner records in every summary and sweep.json.
COPY Cargo.toml Cargo.lock ./
COPY .git .git
COPY shared shared
COPY follower follower
COPY leader leader
COPY scenarios scenarios
COPY tests tests
# Caches make a rebuild after a source edit take minutes instead of the whole release build;
# the binary is copied out of the cached target folder within the same step.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/opt/tandem/target \
    cargo build --release --locked -p tandem-scenarios \
 && cp target/release/tandem-scenarios /usr/local/bin/tandem-scenarios

FROM debian:bookworm-slim
COPY --from=build /usr/local/bin/tandem-scenarios /usr/local/bin/tandem-scenarios
COPY scenarios/cases /opt/tandem/scenarios/cases
COPY scenarios/sweeps /opt/tandem/scenarios/sweeps
# A numeric non-root user, so that Kubernetes' runAsNonRoot can check it; /out is a default
# output folder it can write when nothing is mounted there.
RUN groupadd --system --gid 10001 tandem \
 && useradd --system --uid 10001 --gid tandem --no-create-home --home-dir /nonexistent \
      --shell /usr/sbin/nologin tandem \
 && mkdir /out && chown tandem:tandem /out
USER 10001:10001
WORKDIR /opt/tandem
ENTRYPOINT ["tandem-scenarios"]
