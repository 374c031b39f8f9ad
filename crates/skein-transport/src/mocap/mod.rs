//! Mocap clients: the station's side of NatNet, Qualisys RT and VRPN, behind `MocapSource`.

pub mod natnet;
pub mod qualisys;
pub mod vrpn;
