//! NatNet bitstream versions and the layout changes between them.

use std::fmt;

/// A NatNet bitstream version, `[major, minor, build, revision]` as in the server info.
///
/// Layouts that differ between versions take one explicitly. The codec handles 3.0 to 4.x:
/// 4.0 adds marker names to rigid-body descriptions, 4.1 adds a byte size after every section
/// count and description type, an asset section in frames and a precision timestamp in the
/// frame suffix, 4.2 adds an orientation to rigid-body descriptions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Version {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Build number (no layout depends on it).
    pub build: u8,
    /// Revision (no layout depends on it).
    pub revision: u8,
}

impl Version {
    /// NatNet 3.0 (Motive 2.0).
    pub const V3_0: Self = Self::new(3, 0);
    /// NatNet 3.1.
    pub const V3_1: Self = Self::new(3, 1);
    /// NatNet 4.0 (Motive 3.0).
    pub const V4_0: Self = Self::new(4, 0);
    /// NatNet 4.1 (Motive 3.1).
    pub const V4_1: Self = Self::new(4, 1);
    /// NatNet 4.2.
    pub const V4_2: Self = Self::new(4, 2);

    /// `major.minor.0.0`.
    pub const fn new(major: u8, minor: u8) -> Self {
        Self { major, minor, build: 0, revision: 0 }
    }

    /// The four bytes as the wire carries them.
    pub const fn to_bytes(self) -> [u8; 4] {
        [self.major, self.minor, self.build, self.revision]
    }

    /// From the four wire bytes.
    pub const fn from_bytes(b: [u8; 4]) -> Self {
        Self { major: b[0], minor: b[1], build: b[2], revision: b[3] }
    }

    /// Whether the codec can encode and decode frames and model definitions of this version
    /// (major 3 or 4).
    pub const fn is_supported(self) -> bool {
        self.major == 3 || self.major == 4
    }

    /// From 4.1: every frame section count and every description type is followed by an
    /// `i32` byte size; frames carry assets and a precision timestamp.
    pub const fn has_byte_sizes(self) -> bool {
        self.major > 4 || (self.major == 4 && self.minor >= 1)
    }

    /// From 4.0: rigid-body description markers carry names.
    pub const fn has_marker_names(self) -> bool {
        self.major >= 4
    }

    /// From 4.2: rigid-body descriptions carry an orientation after the offset.
    pub const fn has_description_orientation(self) -> bool {
        self.major > 4 || (self.major == 4 && self.minor >= 2)
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}.{}", self.major, self.minor, self.build, self.revision)
    }
}
