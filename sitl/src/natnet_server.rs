//! NatNet server emulator: SITL poses served as OptiTrack Motive serves them.
