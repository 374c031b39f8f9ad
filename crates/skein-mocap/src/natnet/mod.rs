//! NatNet (OptiTrack Motive) wire format: pure codec.
