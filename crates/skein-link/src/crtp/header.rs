//! The CRTP header byte: `port << 4 | link << 2 | channel` (`crtp.h` in the firmware,
//! `CRTPPacket._update_header` in cflib's `crtpstack.py`).

/// Port of the parameter subsystem (TOC, read, write, misc).
pub const PORT_PARAM: u8 = 0x02;
/// Port of the log subsystem (TOC, block control, data).
pub const PORT_LOG: u8 = 0x05;
/// Port of the localization service (external position/pose, legacy emergency stop).
pub const PORT_LOCALIZATION: u8 = 0x06;
/// Port of the generic commander (setpoints on channel 0, meta commands on channel 1).
pub const PORT_COMMANDER_GENERIC: u8 = 0x07;
/// Port of the high-level commander (take-off, land, go-to, trajectories).
pub const PORT_HIGH_LEVEL: u8 = 0x08;
/// Port of the supervisor (arming, emergency stop; CRTP protocol 12 and later).
pub const PORT_SUPERVISOR: u8 = 0x09;
/// Port of the platform service (legacy arming before protocol 12).
pub const PORT_PLATFORM: u8 = 0x0D;
/// Port of link control (and of the null packet).
pub const PORT_LINK: u8 = 0x0F;

/// The link bits (3:2) cflib sets in every header, for the bootloader's sake.
const LINK_BITS: u8 = 0b11 << 2;

/// The bits of a header that carry port and channel.
const PORT_CHANNEL_MASK: u8 = 0xF3;

/// A null packet (port 15, channel 3, no payload): what a link sends to poll a drone.
pub const NULL_PACKET: [u8; 1] = [0xFF];

/// The header byte for `port` (low 4 bits used) and `channel` (low 2 bits used), with the link
/// bits set to `0b11` as cflib does.
pub fn header(port: u8, channel: u8) -> u8 {
    (port & 0x0F) << 4 | LINK_BITS | (channel & 0x03)
}

/// The port of a header byte.
pub fn port_of(hdr: u8) -> u8 {
    hdr >> 4
}

/// The channel of a header byte.
pub fn channel_of(hdr: u8) -> u8 {
    hdr & 0x03
}

/// Whether `packet` is a null packet: `(header & 0xF3) == 0xF3`, whatever its link bits and
/// payload. An empty slice is not.
pub fn is_null(packet: &[u8]) -> bool {
    packet.first().is_some_and(|&h| h & PORT_CHANNEL_MASK == PORT_CHANNEL_MASK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_sets_link_bits_like_cflib() {
        assert_eq!(header(PORT_COMMANDER_GENERIC, 0), 0x7C);
        assert_eq!(header(PORT_COMMANDER_GENERIC, 1), 0x7D);
        assert_eq!(header(PORT_LOCALIZATION, 2), 0x6E);
        assert_eq!(header(PORT_SUPERVISOR, 1), 0x9D);
        assert_eq!(header(PORT_LINK, 3), 0xFF);
    }

    #[test]
    fn header_masks_out_of_range_inputs() {
        assert_eq!(header(0x17, 5), header(0x07, 1));
    }

    #[test]
    fn port_and_channel_ignore_link_bits() {
        for link in 0..4u8 {
            let h = 0x80 | link << 2 | 0x02;
            assert_eq!(port_of(h), 8);
            assert_eq!(channel_of(h), 2);
        }
    }

    #[test]
    fn null_packets_are_recognised_under_the_mask() {
        assert!(is_null(&NULL_PACKET));
        assert!(is_null(&[0xF3]));
        assert!(is_null(&[0xF7, 1, 2]));
        assert!(!is_null(&[0xF2]));
        assert!(!is_null(&[0x7C]));
        assert!(!is_null(&[]));
    }
}
