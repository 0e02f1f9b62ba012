# The docksim image for clusters (README: "Clusters: Slurm and Kubernetes").
# NOT built or run by this project's CI or on its development machine (no container
# engine there): build it yourself, e.g.
#   docker build -f Containerfile -t docksim:latest .      (or: podman build ...)
# The binary is /usr/local/bin/docksim; the working directory /opt/docksim holds scenes/,
# so the README's `docksim batch scenes/z-motion.json ...` runs as written.

# Builder: the workspace's Rust (Cargo.toml: rust-version 1.95).
FROM docker.io/library/rust:1.95-bookworm AS builder
WORKDIR /src
COPY . .
# x86-64 builds target x86-64-v3 (.cargo/config.toml): for cluster nodes older than
# Haswell (2013) / Excavator (2015), put `ENV RUSTFLAGS="-C target-cpu=x86-64"` here.
RUN cargo build --release --locked -p sim --bin docksim

# Runtime: Debian slim with EGL (libegl1, the loader), Mesa's EGL and llvmpipe (the
# renderer's software adapter when the node has no GPU).
FROM docker.io/library/debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri \
    && rm -rf /var/lib/apt/lists/*
COPY --from=builder /src/target/release/docksim /usr/local/bin/docksim
WORKDIR /opt/docksim
COPY scenes/ scenes/
ENTRYPOINT []
CMD ["docksim", "--help"]
