//! The value types of the Crazyflie's log and parameter subsystems, and their little-endian
//! wire forms.
//!
//! Log variables (`log.h`: `LOG_UINT8` 1 ... `LOG_FP16` 8; cflib `LogTocElement.types`) and
//! parameters (`param.h`: bits 1:0 size, bit 2 float, bit 3 unsigned; cflib
//! `ParamTocElement.types`) name the same C types with different codes; [`ValueType`] is the
//! type, [`ValueType::log_code`] and [`ValueType::param_code`] its two codes.
//!
//! FP16 is IEEE binary16. The firmware's `single2half` (`num.c`) rounds half up on the first
//! dropped mantissa bit, flushes values below 2^-14 to zero and saturates above 65504 to
//! infinity; [`fp16_from_f32`] does the same, [`f32_from_fp16`] is exact (cflib's
//! `struct.unpack('<e')`).

use super::CrtpError;

/// A C type a log variable or parameter has on board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ValueType {
    /// `uint8_t`.
    U8,
    /// `uint16_t`.
    U16,
    /// `uint32_t`.
    U32,
    /// `uint64_t` (parameters only).
    U64,
    /// `int8_t`.
    I8,
    /// `int16_t`.
    I16,
    /// `int32_t`.
    I32,
    /// `int64_t` (parameters only).
    I64,
    /// IEEE binary16.
    F16,
    /// `float`.
    F32,
    /// `double` (parameters only).
    F64,
}

/// The log codes, in `log.h` order (index + 1 is the code).
const LOG_TYPES: [ValueType; 8] = [
    ValueType::U8,
    ValueType::U16,
    ValueType::U32,
    ValueType::I8,
    ValueType::I16,
    ValueType::I32,
    ValueType::F32,
    ValueType::F16,
];

/// `(code, type)` of every parameter type cflib 0.1.34 knows (`ParamTocElement.types`).
const PARAM_TYPES: [(u8, ValueType); 11] = [
    (0x00, ValueType::I8),
    (0x01, ValueType::I16),
    (0x02, ValueType::I32),
    (0x03, ValueType::I64),
    (0x05, ValueType::F16),
    (0x06, ValueType::F32),
    (0x07, ValueType::F64),
    (0x08, ValueType::U8),
    (0x09, ValueType::U16),
    (0x0A, ValueType::U32),
    (0x0B, ValueType::U64),
];

impl ValueType {
    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 | Self::F16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::U64 | Self::I64 | Self::F64 => 8,
        }
    }

    /// The log subsystem's code (`LOG_UINT8` = 1 ... `LOG_FP16` = 8); `None` for the 64-bit
    /// types, which cannot be logged.
    pub fn log_code(self) -> Option<u8> {
        LOG_TYPES.iter().position(|t| *t == self).and_then(|i| u8::try_from(i + 1).ok())
    }

    /// The type of log code `code` (its low 4 bits; the high ones select the storage type in
    /// a create-block request).
    pub fn from_log_code(code: u8) -> Option<Self> {
        LOG_TYPES.get(usize::from(code & 0x0F).checked_sub(1)?).copied()
    }

    /// The parameter subsystem's code (`PARAM_UINT8` = 0x08, `PARAM_FLOAT` = 0x06, ...).
    pub fn param_code(self) -> u8 {
        PARAM_TYPES.iter().find(|(_, t)| *t == self).map_or(0, |(c, _)| *c)
    }

    /// The type of parameter code `code` (its low 4 bits, `PARAM_TYPE_MASK`).
    pub fn from_param_code(code: u8) -> Option<Self> {
        PARAM_TYPES.iter().find(|(c, _)| *c == code & 0x0F).map(|(_, t)| *t)
    }

    /// A floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, Self::F16 | Self::F32 | Self::F64)
    }

    /// The C name cflib uses (`uint8_t`, `FP16`, `float`, ...).
    pub fn c_name(self) -> &'static str {
        match self {
            Self::U8 => "uint8_t",
            Self::U16 => "uint16_t",
            Self::U32 => "uint32_t",
            Self::U64 => "uint64_t",
            Self::I8 => "int8_t",
            Self::I16 => "int16_t",
            Self::I32 => "int32_t",
            Self::I64 => "int64_t",
            Self::F16 => "FP16",
            Self::F32 => "float",
            Self::F64 => "double",
        }
    }
}

/// One log or parameter value, as it travels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `uint8_t`.
    U8(u8),
    /// `uint16_t`.
    U16(u16),
    /// `uint32_t`.
    U32(u32),
    /// `uint64_t`.
    U64(u64),
    /// `int8_t`.
    I8(i8),
    /// `int16_t`.
    I16(i16),
    /// `int32_t`.
    I32(i32),
    /// `int64_t`.
    I64(i64),
    /// IEEE binary16, as its bits.
    F16(u16),
    /// `float`.
    F32(f32),
    /// `double`.
    F64(f64),
}

impl Value {
    /// Its type.
    pub fn ty(&self) -> ValueType {
        match self {
            Self::U8(_) => ValueType::U8,
            Self::U16(_) => ValueType::U16,
            Self::U32(_) => ValueType::U32,
            Self::U64(_) => ValueType::U64,
            Self::I8(_) => ValueType::I8,
            Self::I16(_) => ValueType::I16,
            Self::I32(_) => ValueType::I32,
            Self::I64(_) => ValueType::I64,
            Self::F16(_) => ValueType::F16,
            Self::F32(_) => ValueType::F32,
            Self::F64(_) => ValueType::F64,
        }
    }

    /// The value as an `f64` (64-bit integers beyond 2^53 are rounded).
    #[allow(clippy::cast_precision_loss)] // documented: 64-bit integers round
    pub fn as_f64(&self) -> f64 {
        match *self {
            Self::U8(v) => f64::from(v),
            Self::U16(v) => f64::from(v),
            Self::U32(v) => f64::from(v),
            Self::U64(v) => v as f64,
            Self::I8(v) => f64::from(v),
            Self::I16(v) => f64::from(v),
            Self::I32(v) => f64::from(v),
            Self::I64(v) => v as f64,
            Self::F16(bits) => f64::from(f32_from_fp16(bits)),
            Self::F32(v) => f64::from(v),
            Self::F64(v) => v,
        }
    }

    /// The little-endian bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        match *self {
            Self::U8(v) => vec![v],
            Self::U16(v) => v.to_le_bytes().to_vec(),
            Self::U32(v) => v.to_le_bytes().to_vec(),
            Self::U64(v) => v.to_le_bytes().to_vec(),
            Self::I8(v) => v.to_le_bytes().to_vec(),
            Self::I16(v) => v.to_le_bytes().to_vec(),
            Self::I32(v) => v.to_le_bytes().to_vec(),
            Self::I64(v) => v.to_le_bytes().to_vec(),
            Self::F16(bits) => bits.to_le_bytes().to_vec(),
            Self::F32(v) => v.to_le_bytes().to_vec(),
            Self::F64(v) => v.to_le_bytes().to_vec(),
        }
    }

    /// A value of type `ty` from exactly `ty.size()` little-endian bytes. Any bit pattern is a
    /// value (NaN floats included).
    ///
    /// # Errors
    /// [`CrtpError::BadLength`] if `bytes` is not `ty.size()` long.
    pub fn from_bytes(ty: ValueType, bytes: &[u8]) -> Result<Self, CrtpError> {
        let bad = || CrtpError::BadLength { expected: ty.size(), got: bytes.len() };
        if bytes.len() != ty.size() {
            return Err(bad());
        }
        let b2 = || <[u8; 2]>::try_from(bytes).map_err(|_| bad());
        let b4 = || <[u8; 4]>::try_from(bytes).map_err(|_| bad());
        let b8 = || <[u8; 8]>::try_from(bytes).map_err(|_| bad());
        Ok(match ty {
            ValueType::U8 => Self::U8(bytes.first().copied().ok_or_else(bad)?),
            ValueType::I8 => Self::I8(i8::from_le_bytes([bytes.first().copied().ok_or_else(bad)?])),
            ValueType::U16 => Self::U16(u16::from_le_bytes(b2()?)),
            ValueType::I16 => Self::I16(i16::from_le_bytes(b2()?)),
            ValueType::F16 => Self::F16(u16::from_le_bytes(b2()?)),
            ValueType::U32 => Self::U32(u32::from_le_bytes(b4()?)),
            ValueType::I32 => Self::I32(i32::from_le_bytes(b4()?)),
            ValueType::F32 => Self::F32(f32::from_le_bytes(b4()?)),
            ValueType::U64 => Self::U64(u64::from_le_bytes(b8()?)),
            ValueType::I64 => Self::I64(i64::from_le_bytes(b8()?)),
            ValueType::F64 => Self::F64(f64::from_le_bytes(b8()?)),
        })
    }

    /// `v` as a value of type `ty`: integers must be whole and in range, floats finite and
    /// within range of their type (FP16 rounds as the firmware does). Nothing is clamped.
    ///
    /// # Errors
    /// [`CrtpError::NonFinite`] or [`CrtpError::OutOfRange`] (also for a fraction given to an
    /// integer type), with `field` = "value".
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // whole and range checked
    pub fn from_f64(ty: ValueType, v: f64) -> Result<Self, CrtpError> {
        let field = "value";
        if !v.is_finite() {
            return Err(CrtpError::NonFinite { field });
        }
        let out = || CrtpError::OutOfRange { field, value: v };
        // Whole and in [lo, hi) (the bounds of the 64-bit types are exact powers of two).
        let int = |lo: f64, hi: f64| if v.fract() == 0.0 && v >= lo && v < hi { Ok(v) } else { Err(out()) };
        const TWO_63: f64 = 9_223_372_036_854_775_808.0;
        Ok(match ty {
            ValueType::U8 => Self::U8(int(0.0, 256.0)? as u8),
            ValueType::U16 => Self::U16(int(0.0, 65_536.0)? as u16),
            ValueType::U32 => Self::U32(int(0.0, 4_294_967_296.0)? as u32),
            ValueType::U64 => Self::U64(int(0.0, 2.0 * TWO_63)? as u64),
            ValueType::I8 => Self::I8(int(-128.0, 128.0)? as i8),
            ValueType::I16 => Self::I16(int(-32_768.0, 32_768.0)? as i16),
            ValueType::I32 => Self::I32(int(-2_147_483_648.0, 2_147_483_648.0)? as i32),
            ValueType::I64 => Self::I64(int(-TWO_63, TWO_63)? as i64),
            ValueType::F16 => {
                let bits = fp16_from_f32(super::wire::to_f32(field, v)?);
                if f32_from_fp16(bits).is_finite() { Self::F16(bits) } else { return Err(out()) }
            }
            ValueType::F32 => Self::F32(super::wire::to_f32(field, v)?),
            ValueType::F64 => Self::F64(v),
        })
    }

    /// Same value, bit for bit (floats compared by their bits, so NaNs compare too).
    pub fn same_bits(&self, other: &Self) -> bool {
        self.ty() == other.ty() && self.to_bytes() == other.to_bytes()
    }
}

/// IEEE binary16 bits of `v`, as the firmware's `single2half` makes them: round half up on
/// the first dropped bit, below 2^-14 (normal FP16 range) zero, above the range infinity, NaN
/// `0x7E00`.
pub fn fp16_from_f32(v: f32) -> u16 {
    let bits = v.to_bits();
    let sign = bits >> 31;
    let exp = (bits >> 23) & 0xFF;
    #[allow(clippy::cast_possible_truncation)] // every branch fits 16 bits
    let half = |x: u32| x as u16;
    if exp == 0xFF && bits & 0x007F_FFFF != 0 {
        return 0x7E00;
    }
    if exp > 127 + 15 {
        return half(sign << 15 | 0x7C00);
    }
    if exp < 127 - 15 {
        return 0;
    }
    let mantissa = ((bits >> 13) & 0x3FF) + ((bits >> 12) & 1);
    half((sign << 15) | (((exp + 15 - 127) << 10) + mantissa))
}

/// The `f32` of IEEE binary16 bits (exact: every binary16 is an `f32`; subnormals included).
pub fn f32_from_fp16(bits: u16) -> f32 {
    let sign = if bits & 0x8000 != 0 { -1.0f32 } else { 1.0 };
    let exp = i32::from((bits >> 10) & 0x1F);
    let mantissa = f32::from(bits & 0x3FF);
    match exp {
        0 => sign * mantissa * 2f32.powi(-24),
        0x1F if mantissa == 0.0 => sign * f32::INFINITY,
        0x1F => f32::NAN,
        _ => sign * (1.0 + mantissa / 1024.0) * 2f32.powi(exp - 15),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_the_firmwares() {
        assert_eq!(ValueType::U8.log_code(), Some(1));
        assert_eq!(ValueType::F32.log_code(), Some(7));
        assert_eq!(ValueType::F16.log_code(), Some(8));
        assert_eq!(ValueType::I8.log_code(), Some(4));
        assert_eq!(ValueType::U64.log_code(), None);
        assert_eq!(ValueType::from_log_code(0x77), Some(ValueType::F32), "storage nibble ignored");
        assert_eq!(ValueType::from_log_code(0), None);
        assert_eq!(ValueType::from_log_code(9), None);
        assert_eq!(ValueType::U8.param_code(), 0x08);
        assert_eq!(ValueType::F32.param_code(), 0x06);
        assert_eq!(ValueType::I8.param_code(), 0x00);
        assert_eq!(ValueType::from_param_code(0x68), Some(ValueType::U8), "core and read-only bits ignored");
        assert_eq!(ValueType::from_param_code(0x04), None);
        for t in PARAM_TYPES.map(|(_, t)| t) {
            assert_eq!(ValueType::from_param_code(t.param_code()), Some(t));
        }
    }

    #[test]
    fn from_f64_refuses_what_does_not_fit() {
        assert_eq!(Value::from_f64(ValueType::U8, 2.0), Ok(Value::U8(2)));
        assert!(Value::from_f64(ValueType::U8, 256.0).is_err());
        assert!(Value::from_f64(ValueType::U8, -1.0).is_err());
        assert!(Value::from_f64(ValueType::U8, 1.5).is_err());
        assert_eq!(Value::from_f64(ValueType::I16, -32_768.0), Ok(Value::I16(i16::MIN)));
        assert_eq!(Value::from_f64(ValueType::F32, 0.5), Ok(Value::F32(0.5)));
        assert!(Value::from_f64(ValueType::F32, 1e40).is_err());
        assert!(matches!(Value::from_f64(ValueType::F64, f64::NAN), Err(CrtpError::NonFinite { .. })));
        assert!(Value::from_f64(ValueType::F16, 1e6).is_err());
        assert_eq!(Value::from_f64(ValueType::F16, 1.5), Ok(Value::F16(0x3E00)));
    }

    #[test]
    fn bytes_round_trip_and_lengths_are_checked() {
        let v = Value::I32(-123_456);
        assert_eq!(Value::from_bytes(ValueType::I32, &v.to_bytes()), Ok(v));
        assert_eq!(Value::from_bytes(ValueType::U16, &[1]), Err(CrtpError::BadLength { expected: 2, got: 1 }));
        let nan = Value::from_bytes(ValueType::F32, &f32::NAN.to_le_bytes()).unwrap();
        assert!(nan.same_bits(&nan));
    }

    #[test]
    fn fp16_as_the_firmware_and_ieee() {
        assert_eq!(fp16_from_f32(1.0), 0x3C00);
        assert_eq!(fp16_from_f32(-2.0), 0xC000);
        assert_eq!(fp16_from_f32(65504.0), 0x7BFF);
        assert_eq!(fp16_from_f32(1e6), 0x7C00);
        assert_eq!(fp16_from_f32(-1e6), 0xFC00);
        assert_eq!(fp16_from_f32(f32::NAN), 0x7E00);
        assert_eq!(fp16_from_f32(1e-6), 0, "no subnormals");
        // 1 + 2^-11 is half way between two FP16 values: the firmware rounds up.
        assert_eq!(fp16_from_f32(1.0 + 2f32.powi(-11)), 0x3C01);
        assert_eq!(f32_from_fp16(0x3C00), 1.0);
        assert_eq!(f32_from_fp16(0x7BFF), 65504.0);
        assert_eq!(f32_from_fp16(0x0001), 2f32.powi(-24));
        assert_eq!(f32_from_fp16(0xFC00), f32::NEG_INFINITY);
        assert!(f32_from_fp16(0x7E00).is_nan());
        for bits in (0..=u16::MAX).filter(|b| (b >> 10) & 0x1F != 0 && (b >> 10) & 0x1F != 0x1F) {
            assert_eq!(fp16_from_f32(f32_from_fp16(bits)), bits, "{bits:#06x}");
        }
    }
}
