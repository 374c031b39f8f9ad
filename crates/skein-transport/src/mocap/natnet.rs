//! NatNet client (unicast and multicast) behind `MocapSource`.
