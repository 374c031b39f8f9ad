//! Qualisys Track Manager real-time protocol (QTM RT): pure codec.
