//! Little-endian field writers and readers shared by the CRTP message modules. Writers check
//! every value (finite, fits its wire type); readers never index, so they cannot panic.

use skein_types::Vec3;

use super::{CrtpError, MAX_PACKET, header};

/// Millimetres (or mm/s, mm/s², mrad/s) per SI unit.
const MILLI: f64 = 1000.0;

/// Builds one packet: header byte, then fields.
pub(super) struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// A packet for `port`/`channel`.
    pub(super) fn new(port: u8, channel: u8) -> Self {
        let mut buf = Vec::with_capacity(MAX_PACKET);
        buf.push(header(port, channel));
        Self { buf }
    }

    /// One byte.
    pub(super) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A boolean as one byte, 0 or 1.
    pub(super) fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `u32`.
    pub(super) fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `v` as an `f32`.
    pub(super) fn f32(&mut self, field: &'static str, v: f64) -> Result<(), CrtpError> {
        self.buf.extend_from_slice(&to_f32(field, v)?.to_le_bytes());
        Ok(())
    }

    /// The three components of `v` as `f32`s.
    pub(super) fn vec_f32(&mut self, field: &'static str, v: &Vec3) -> Result<(), CrtpError> {
        for c in v.iter() {
            self.f32(field, *c)?;
        }
        Ok(())
    }

    /// `v` (SI) in thousandths, rounded to the nearest, as an `i16`.
    pub(super) fn milli(&mut self, field: &'static str, v: f64) -> Result<(), CrtpError> {
        self.buf.extend_from_slice(&to_milli(field, v)?.to_le_bytes());
        Ok(())
    }

    /// The three components of `v` (SI) in thousandths, as `i16`s.
    pub(super) fn vec_milli(&mut self, field: &'static str, v: &Vec3) -> Result<(), CrtpError> {
        for c in v.iter() {
            self.milli(field, *c)?;
        }
        Ok(())
    }

    /// The finished packet.
    pub(super) fn finish(self) -> Vec<u8> {
        debug_assert!(self.buf.len() <= MAX_PACKET, "CRTP packet of {} bytes", self.buf.len());
        self.buf
    }
}

/// `v` as an `f32`: refused if not finite, or too large for an `f32`.
pub(super) fn to_f32(field: &'static str, v: f64) -> Result<f32, CrtpError> {
    if !v.is_finite() {
        return Err(CrtpError::NonFinite { field });
    }
    #[allow(clippy::cast_possible_truncation)] // the point: f64 -> f32, range checked below
    let f = v as f32;
    if f.is_finite() { Ok(f) } else { Err(CrtpError::OutOfRange { field, value: v }) }
}

/// `v` (SI) in thousandths rounded to the nearest (half away from zero), as an `i16`: refused
/// if not finite or outside `i16` (about ±32.767 m).
pub(super) fn to_milli(field: &'static str, v: f64) -> Result<i16, CrtpError> {
    if !v.is_finite() {
        return Err(CrtpError::NonFinite { field });
    }
    let r = (v * MILLI).round();
    if r < f64::from(i16::MIN) || r > f64::from(i16::MAX) {
        return Err(CrtpError::OutOfRange { field, value: v });
    }
    #[allow(clippy::cast_possible_truncation)] // integral and in range: exact
    Ok(r as i16)
}

/// Reads the fields of a payload whose length has been checked.
pub(super) struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    /// A reader over `payload`, which must be exactly `expected` bytes long.
    pub(super) fn exact(payload: &'a [u8], expected: usize) -> Result<Self, CrtpError> {
        if payload.len() == expected {
            Ok(Self { rest: payload })
        } else {
            Err(CrtpError::BadLength { expected, got: payload.len() })
        }
    }

    /// The next `N` bytes (a short payload is reported, though `exact` rules it out).
    fn take<const N: usize>(&mut self) -> Result<[u8; N], CrtpError> {
        let Some((head, rest)) = self.rest.split_first_chunk::<N>() else {
            return Err(CrtpError::BadLength { expected: N, got: self.rest.len() });
        };
        self.rest = rest;
        Ok(*head)
    }

    /// One byte.
    pub(super) fn u8(&mut self) -> Result<u8, CrtpError> {
        self.take::<1>().map(|[b]| b)
    }

    /// A boolean byte: 0 or 1, anything else refused.
    pub(super) fn bool(&mut self, field: &'static str) -> Result<bool, CrtpError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(CrtpError::BadBool { field, value }),
        }
    }

    /// A `u32`.
    pub(super) fn u32(&mut self) -> Result<u32, CrtpError> {
        self.take::<4>().map(u32::from_le_bytes)
    }

    /// A finite `f32`, widened.
    pub(super) fn f32(&mut self, field: &'static str) -> Result<f64, CrtpError> {
        let v = f32::from_le_bytes(self.take::<4>()?);
        if v.is_finite() { Ok(f64::from(v)) } else { Err(CrtpError::NonFinite { field }) }
    }

    /// Three finite `f32`s.
    pub(super) fn vec_f32(&mut self, field: &'static str) -> Result<Vec3, CrtpError> {
        Ok(Vec3::new(self.f32(field)?, self.f32(field)?, self.f32(field)?))
    }

    /// An `i16` in thousandths, in SI.
    pub(super) fn milli(&mut self) -> Result<f64, CrtpError> {
        self.take::<2>().map(|b| f64::from(i16::from_le_bytes(b)) / MILLI)
    }

    /// Three `i16`s in thousandths, in SI.
    pub(super) fn vec_milli(&mut self) -> Result<Vec3, CrtpError> {
        Ok(Vec3::new(self.milli()?, self.milli()?, self.milli()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn milli_rounds_to_nearest_and_refuses_what_does_not_fit() {
        assert_eq!(to_milli("x", 1.2344), Ok(1234));
        assert_eq!(to_milli("x", 1.2346), Ok(1235));
        assert_eq!(to_milli("x", -1.2346), Ok(-1235));
        assert_eq!(to_milli("x", 32.767), Ok(i16::MAX));
        assert_eq!(to_milli("x", -32.768), Ok(i16::MIN));
        assert_eq!(to_milli("x", 32.768), Err(CrtpError::OutOfRange { field: "x", value: 32.768 }));
        assert_eq!(to_milli("x", -32.769), Err(CrtpError::OutOfRange { field: "x", value: -32.769 }));
        assert_eq!(to_milli("x", f64::NAN), Err(CrtpError::NonFinite { field: "x" }));
        assert_eq!(to_milli("x", f64::INFINITY), Err(CrtpError::NonFinite { field: "x" }));
    }

    #[test]
    fn every_i16_survives_decode_then_encode() {
        for i in i16::MIN..=i16::MAX {
            let v = f64::from(i) / MILLI;
            assert_eq!(to_milli("x", v), Ok(i));
        }
    }

    #[test]
    fn f32_refuses_non_finite_and_too_large() {
        assert_eq!(to_f32("y", 1.5), Ok(1.5));
        assert_eq!(to_f32("y", f64::NEG_INFINITY), Err(CrtpError::NonFinite { field: "y" }));
        assert_eq!(to_f32("y", 1e39), Err(CrtpError::OutOfRange { field: "y", value: 1e39 }));
        assert_eq!(to_f32("y", f64::from(f32::MAX)), Ok(f32::MAX));
    }

    #[test]
    fn reader_checks_length_and_booleans() {
        assert!(matches!(Reader::exact(&[1, 2], 3), Err(CrtpError::BadLength { expected: 3, got: 2 })));
        let mut r = Reader::exact(&[0, 1, 2], 3).unwrap();
        assert_eq!(r.bool("b"), Ok(false));
        assert_eq!(r.bool("b"), Ok(true));
        assert_eq!(r.bool("b"), Err(CrtpError::BadBool { field: "b", value: 2 }));
        assert!(matches!(r.u8(), Err(CrtpError::BadLength { .. })));
    }

    #[test]
    fn reader_refuses_non_finite_floats() {
        let nan = f32::NAN.to_le_bytes();
        let mut r = Reader::exact(&nan, 4).unwrap();
        assert_eq!(r.f32("z"), Err(CrtpError::NonFinite { field: "z" }));
    }
}
