//! VRPN tracker messages: pure codec.
