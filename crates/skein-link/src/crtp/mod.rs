//! CRTP codec (Crazyflie): pure, no I/O. See `docs/links.md`.
