//! MAVLink codec helpers for PX4 / ArduPilot: pure, no I/O. See `docs/links.md`.
