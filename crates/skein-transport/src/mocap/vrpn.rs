//! VRPN tracker client behind `MocapSource`.
