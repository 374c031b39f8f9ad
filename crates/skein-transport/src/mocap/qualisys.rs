//! Qualisys RT client (TCP, 6D) behind `MocapSource`.
