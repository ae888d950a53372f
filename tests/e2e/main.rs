//! End-to-end tests: one target that starts the real binaries.
