//! The 32-bit quaternion compression of the Crazyflie (`quatcompress.h` in the firmware,
//! `compress_quaternion` in cflib's `utils/encoding.py`).
//!
//! Components in x, y, z, w order. Bits 31:30 hold the index of the largest component (by
//! magnitude; the lowest index wins a tie); the quaternion is negated if needed so that it is
//! positive and need not be sent. The other three follow from the lowest index up, 10 bits each
//! (the first in the highest bits): a sign bit, then a 9-bit magnitude
//! `floor(511 * |q_i| / sqrt(1/2) + 0.5)`.

use skein_types::UnitQuaternion;

/// Largest magnitude of a 9-bit field.
const MAG_MAX: u32 = (1 << 9) - 1;

/// Largest magnitude of a non-largest component of a unit quaternion, computed as cflib does
/// (`1.0 / np.sqrt(2)`, one ulp below `FRAC_1_SQRT_2`) so that our codes match its bit for bit.
fn small_max() -> f64 {
    1.0 / std::f64::consts::SQRT_2
}

/// The unit quaternion with components `x, y, z, w` normalised.
pub(super) fn quat_normalized(x: f64, y: f64, z: f64, w: f64) -> UnitQuaternion<f64> {
    let mut q = UnitQuaternion::<f64>::identity().into_inner();
    q.coords.x = x;
    q.coords.y = y;
    q.coords.z = z;
    q.coords.w = w;
    UnitQuaternion::new_normalize(q)
}

/// The quaternion with components `x, y, z, w` taken as they are (the caller has checked that
/// it is close to unit).
pub(super) fn quat_unchecked(x: f64, y: f64, z: f64, w: f64) -> UnitQuaternion<f64> {
    let mut q = UnitQuaternion::<f64>::identity().into_inner();
    q.coords.x = x;
    q.coords.y = y;
    q.coords.z = z;
    q.coords.w = w;
    UnitQuaternion::new_unchecked(q)
}

/// Compress `q` to 32 bits, as cflib's `compress_quaternion` (in `f64`, after dividing by the
/// norm like cflib) and the firmware's `quatcompress`. The identity gives `0xC000_0000`. A
/// non-finite quaternion gives an unspecified code; [`super::encode`] refuses those first.
pub fn compress_quat(q: &UnitQuaternion<f64>) -> u32 {
    let c = &q.coords;
    let norm = c.norm();
    let v = [c.x / norm, c.y / norm, c.z / norm, c.w / norm];
    let mut largest = 0usize;
    for (i, x) in v.iter().enumerate().skip(1) {
        if x.abs() > v[largest].abs() {
            largest = i;
        }
    }
    let negate = v[largest] < 0.0;
    let sm = small_max();
    #[allow(clippy::cast_possible_truncation)] // 0..=3
    let mut comp = largest as u32;
    for (i, x) in v.iter().enumerate() {
        if i == largest {
            continue;
        }
        let negbit = u32::from((*x < 0.0) ^ negate);
        // Non-negative and below 512 for a unit quaternion; the `min` only guards the bits of
        // the neighbouring field against rounding at exactly 1/sqrt(2).
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let mag = ((f64::from(MAG_MAX) * (x.abs() / sm) + 0.5) as u32).min(MAG_MAX);
        comp = (comp << 10) | (negbit << 9) | mag;
    }
    comp
}

/// Decompress a 32-bit code as the firmware's `quatdecompress` does (in `f64`): the three sent
/// components at the centre of their quantisation step, the largest from the unit norm. Total:
/// a code no unit quaternion compresses to (the three sent components' squares summing to
/// more than 1) still gives a unit quaternion, with the largest component 0.
pub fn decompress_quat(c: u32) -> UnitQuaternion<f64> {
    reconstruct(c, Steps { shrink: 0.0, negative_zero: 0.0 })
}

/// Where in its quantisation step [`reconstruct`] puts a sent component.
#[derive(Clone, Copy)]
struct Steps {
    /// Steps taken off every non-zero magnitude (0: the centre of the step, as the firmware).
    shrink: f64,
    /// Magnitude, in steps, given to a zero magnitude with its sign bit set.
    negative_zero: f64,
}

/// The quaternion of `c` with its sent components placed in their steps as `steps` says,
/// normalised.
fn reconstruct(c: u32, steps: Steps) -> UnitQuaternion<f64> {
    let largest = (c >> 30) as usize;
    let sm = small_max();
    let mut q = [0.0f64; 4];
    let mut rest = c;
    let mut sum_squares = 0.0;
    for i in (0..4).rev() {
        if i == largest {
            continue;
        }
        let mag = rest & MAG_MAX;
        let negative = (rest >> 9) & 1 == 1;
        rest >>= 10;
        let n = match (mag, negative) {
            (0, false) => 0.0,
            (0, true) => steps.negative_zero,
            _ => f64::from(mag) - steps.shrink,
        };
        let v = sm * n / f64::from(MAG_MAX);
        q[i] = if negative { -v } else { v };
        sum_squares += v * v;
    }
    q[largest] = (1.0 - sum_squares).max(0.0).sqrt();
    quat_normalized(q[0], q[1], q[2], q[3])
}

/// The quaternion a decoder should give for code `c`: one that compresses back to exactly `c`,
/// so that decoding and encoding are inverse. That is the firmware's value, except that a
/// zero magnitude with its sign bit set (cflib sends one for a tiny component of the "wrong"
/// sign) becomes a tiny negative value instead of `-0.0`, and that, if the reconstructed
/// largest component does not come out largest (two components of nearly equal magnitude,
/// e.g. a 90° yaw), the sent components are moved towards the bottom of their quantisation
/// step, by as little as does. `None` if none compresses back: no unit quaternion gives `c`.
pub(super) fn decode_compressed(c: u32) -> Option<UnitQuaternion<f64>> {
    /// A millionth of a step: far below the quantisation, still negative.
    const NEGATIVE_ZERO: f64 = 1e-6;
    /// Steps taken off the sent magnitudes, tried in turn; the last is just under half a step,
    /// which still rounds back to the same magnitude.
    const SHRINKS: [f64; 5] = [0.0, 0.125, 0.25, 0.375, 0.499_999];
    SHRINKS
        .into_iter()
        .map(|shrink| reconstruct(c, Steps { shrink, negative_zero: NEGATIVE_ZERO }))
        .find(|q| compress_quat(q) == c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        a.angle_to(b)
    }

    #[test]
    fn identity_compresses_to_c0000000() {
        assert_eq!(compress_quat(&UnitQuaternion::identity()), 0xC000_0000);
        assert_eq!(decompress_quat(0xC000_0000), UnitQuaternion::identity());
    }

    #[test]
    fn negated_quaternion_gives_the_same_code() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 2.0);
        let neg = quat_unchecked(-q.coords.x, -q.coords.y, -q.coords.z, -q.coords.w);
        assert_eq!(compress_quat(&q), compress_quat(&neg));
    }

    #[test]
    fn layout_of_a_rotation_about_x() {
        let q = quat_normalized(0.6, 0.0, 0.0, 0.8);
        let c = compress_quat(&q);
        assert_eq!(c >> 30, 3, "w is largest");
        let x_field = (c >> 20) & 0x3FF;
        assert_eq!(x_field, (511.0f64 * 0.6 / small_max() + 0.5).floor() as u32);
        assert_eq!((c >> 10) & 0x3FF, 0);
        assert_eq!(c & 0x3FF, 0);
        let neg = quat_normalized(0.0, -0.6, 0.0, 0.8);
        assert_eq!((compress_quat(&neg) >> 10) & 0x3FF, 0x200 | x_field, "sign bit of y");
    }

    #[test]
    fn decompression_is_within_quantisation() {
        for (r, p, y) in [(0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (-1.0, 0.5, 3.0), (3.1, -1.5, -2.9), (0.0, 0.0, 1.5)] {
            let q = UnitQuaternion::from_euler_angles(r, p, y);
            let back = decompress_quat(compress_quat(&q));
            assert!(angle_between(&q, &back) < 0.01, "{r} {p} {y}: {}", angle_between(&q, &back));
        }
    }

    #[test]
    fn every_magnitude_survives_decode_then_encode() {
        for largest in 0..4u32 {
            for mag in 0..=MAG_MAX {
                for negative in [0, 1] {
                    let c = largest << 30 | (negative << 9 | mag) << 20;
                    let q = decode_compressed(c).expect("a single sent component always decodes");
                    assert_eq!(compress_quat(&q), c, "{c:#010x}");
                }
            }
        }
    }

    #[test]
    fn ninety_degree_yaw_decodes_and_round_trips() {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let c = compress_quat(&q);
        let back = decode_compressed(c).unwrap();
        assert_eq!(compress_quat(&back), c);
        assert!(angle_between(&q, &back) < 0.01);
    }

    #[test]
    fn impossible_codes_are_refused_by_the_decoder_but_decompress_anyway() {
        // Three sent components at full scale: squares sum to 1.5.
        let c = 3 << 30 | 511 << 20 | 511 << 10 | 511;
        assert_eq!(decode_compressed(c), None);
        let q = decompress_quat(c);
        assert!((q.coords.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn negative_zero_fields_keep_their_sign() {
        // -x about a tiny y: cflib negates (x largest and negative), so the zero y gets a sign bit.
        let q = quat_normalized(-1.0, 1e-9, 0.0, 0.0);
        let c = compress_quat(&q);
        assert_eq!(c, 0x200 << 20 | 0x200 << 10 | 0x200);
        let back = decode_compressed(c).unwrap();
        assert_eq!(compress_quat(&back), c);
        assert!(back.angle_to(&q) < 1e-6);
        assert_eq!(decompress_quat(c).coords.x, 1.0, "the firmware's value");
    }
}
