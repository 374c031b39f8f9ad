//! Log and parameter codec properties: every request and response encodes and decodes back
//! to itself, arbitrary bytes never panic a decoder and what decodes re-encodes to the same
//! packet (header under mask 0xF3), values survive their wire form bit for bit, and FP16
//! rounds within half a step.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_link::crtp::{
    LOG_MAX_DATA, LogData, LogRequest, LogResponse, LogVarSetting, PARAM_FLAG_CORE, PARAM_FLAG_EXTENDED,
    PARAM_FLAG_READ_ONLY, ParamRequest, ParamResponse, TocItem, Value, ValueType, decode_log_request,
    decode_log_response, decode_log_values, decode_param_request, decode_param_response, encode_log_request,
    encode_log_response, encode_log_values, encode_param_request, encode_param_response, f32_from_fp16, fp16_from_f32,
};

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
const ALL_TYPES: [ValueType; 11] = [
    ValueType::U8,
    ValueType::U16,
    ValueType::U32,
    ValueType::U64,
    ValueType::I8,
    ValueType::I16,
    ValueType::I32,
    ValueType::I64,
    ValueType::F16,
    ValueType::F32,
    ValueType::F64,
];

fn log_type() -> impl Strategy<Value = ValueType> {
    prop::sample::select(LOG_TYPES.to_vec())
}

fn any_type() -> impl Strategy<Value = ValueType> {
    prop::sample::select(ALL_TYPES.to_vec())
}

/// A value of `ty` from any bits.
fn value_of(ty: ValueType) -> impl Strategy<Value = Value> {
    prop::collection::vec(any::<u8>(), ty.size()).prop_map(move |b| Value::from_bytes(ty, &b).unwrap())
}

fn value_bytes() -> impl Strategy<Value = Vec<u8>> {
    prop::sample::select(vec![1usize, 2, 4, 8]).prop_flat_map(|n| prop::collection::vec(any::<u8>(), n))
}

/// ISO-8859-1 text without NUL.
fn name(max: usize) -> impl Strategy<Value = String> {
    prop::collection::vec(1u8..=255, 0..=max).prop_map(|b| b.into_iter().map(char::from).collect())
}

fn log_item() -> impl Strategy<Value = TocItem> {
    (any::<u16>(), 1u8..=8, name(12), name(12)).prop_map(|(id, type_code, group, name)| TocItem {
        id,
        type_code,
        group,
        name,
    })
}

fn param_item() -> impl Strategy<Value = TocItem> {
    let flags = prop::sample::subsequence(vec![PARAM_FLAG_EXTENDED, PARAM_FLAG_CORE, PARAM_FLAG_READ_ONLY], 0..=3);
    (any::<u16>(), any_type(), flags, name(12), name(12)).prop_map(|(id, ty, flags, group, name)| TocItem {
        id,
        type_code: flags.iter().fold(ty.param_code(), |acc, f| acc | f),
        group,
        name,
    })
}

fn setting() -> impl Strategy<Value = LogVarSetting> {
    (0u16..0xFFFF, log_type(), log_type()).prop_map(|(toc_id, fetch_as, stored_as)| LogVarSetting {
        toc_id,
        fetch_as,
        stored_as,
    })
}

fn log_request() -> impl Strategy<Value = LogRequest> {
    let vars = || prop::collection::vec(setting(), 0..=9);
    prop_oneof![
        Just(LogRequest::TocInfo),
        any::<u16>().prop_map(|id| LogRequest::TocItem { id }),
        (any::<u8>(), vars()).prop_map(|(block_id, vars)| LogRequest::CreateBlock { block_id, vars }),
        (any::<u8>(), vars()).prop_map(|(block_id, vars)| LogRequest::AppendBlock { block_id, vars }),
        any::<u8>().prop_map(|block_id| LogRequest::DeleteBlock { block_id }),
        (any::<u8>(), any::<u8>()).prop_map(|(block_id, period_10ms)| LogRequest::StartBlock { block_id, period_10ms }),
        (any::<u8>(), any::<u16>()).prop_map(|(block_id, period_ms)| LogRequest::StartBlockMs { block_id, period_ms }),
        any::<u8>().prop_map(|block_id| LogRequest::StopBlock { block_id }),
        Just(LogRequest::Reset),
    ]
}

fn log_response() -> impl Strategy<Value = LogResponse> {
    prop_oneof![
        (any::<u16>(), any::<u32>(), any::<u8>(), any::<u8>())
            .prop_map(|(count, crc, max_blocks, max_ops)| LogResponse::TocInfo { count, crc, max_blocks, max_ops }),
        log_item().prop_filter("fits a packet", |i| i.group.len() + i.name.len() <= 24).prop_map(LogResponse::TocItem),
        Just(LogResponse::NoSuchItem),
        (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(command, block_id, result)| LogResponse::Control {
            command,
            block_id,
            result
        }),
        (any::<u8>(), 0u32..=0x00FF_FFFF, prop::collection::vec(any::<u8>(), 0..=LOG_MAX_DATA))
            .prop_map(|(block_id, timestamp_ms, data)| LogResponse::Data(LogData { block_id, timestamp_ms, data })),
    ]
}

fn param_request() -> impl Strategy<Value = ParamRequest> {
    prop_oneof![
        Just(ParamRequest::TocInfo),
        any::<u16>().prop_map(|id| ParamRequest::TocItem { id }),
        any::<u16>().prop_map(|id| ParamRequest::Read { id }),
        (any::<u16>(), value_bytes()).prop_map(|(id, value)| ParamRequest::Write { id, value }),
        any::<u16>().prop_map(|id| ParamRequest::GetExtendedType { id }),
    ]
}

fn param_response() -> impl Strategy<Value = ParamResponse> {
    prop_oneof![
        (any::<u16>(), any::<u32>()).prop_map(|(count, crc)| ParamResponse::TocInfo { count, crc }),
        param_item()
            .prop_filter("fits a packet", |i| i.group.len() + i.name.len() <= 24)
            .prop_map(ParamResponse::TocItem),
        Just(ParamResponse::NoSuchItem),
        (any::<u16>(), value_bytes()).prop_map(|(id, v)| ParamResponse::Read { id, value: Ok(v) }),
        (any::<u16>(), 1u8..=255).prop_map(|(id, e)| ParamResponse::Read { id, value: Err(e) }),
        (any::<u16>(), value_bytes()).prop_map(|(id, value)| ParamResponse::Write { id, value }),
        (any::<u16>(), value_bytes()).prop_map(|(id, value)| ParamResponse::ValueUpdated { id, value }),
        (any::<u16>(), any::<u8>()).prop_map(|(id, t)| ParamResponse::ExtendedType { id, value: Ok(t) }),
        (any::<u16>(), 1u8..=255).prop_map(|(id, e)| ParamResponse::ExtendedType { id, value: Err(e) }),
    ]
}

/// Same packet under header mask 0xF3.
fn same_packet(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.first().map(|h| h & 0xF3) == b.first().map(|h| h & 0xF3) && a.get(1..) == b.get(1..)
}

/// A packet on `port`: a header with any link bits and channel, then any payload.
fn packet_on(port: u8) -> impl Strategy<Value = Vec<u8>> {
    (0u8..4, 0u8..4, prop::collection::vec(any::<u8>(), 0..=31)).prop_map(move |(link, ch, payload)| {
        let mut p = vec![port << 4 | link << 2 | ch];
        p.extend(payload);
        p
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn log_requests_round_trip(req in log_request()) {
        let p = encode_log_request(&req).unwrap();
        prop_assert!(p.len() <= 31);
        prop_assert_eq!(decode_log_request(&p), Ok(req));
    }

    #[test]
    fn log_responses_round_trip(resp in log_response()) {
        let p = encode_log_response(&resp).unwrap();
        prop_assert!(p.len() <= 31);
        prop_assert_eq!(decode_log_response(&p), Ok(resp));
    }

    #[test]
    fn param_requests_round_trip(req in param_request()) {
        let p = encode_param_request(&req).unwrap();
        prop_assert!(p.len() <= 31);
        prop_assert_eq!(decode_param_request(&p), Ok(req));
    }

    #[test]
    fn param_responses_round_trip(resp in param_response()) {
        let p = encode_param_response(&resp).unwrap();
        prop_assert!(p.len() <= 31);
        prop_assert_eq!(decode_param_response(&p), Ok(resp));
    }

    #[test]
    fn log_decoders_are_total_and_what_decodes_re_encodes(p in packet_on(5), junk in prop::collection::vec(any::<u8>(), 0..40)) {
        for bytes in [&p[..], &junk[..]] {
            if let Ok(req) = decode_log_request(bytes) {
                prop_assert!(same_packet(&encode_log_request(&req).unwrap(), bytes), "{:?}", req);
            }
            if let Ok(resp) = decode_log_response(bytes) {
                prop_assert!(same_packet(&encode_log_response(&resp).unwrap(), bytes), "{:?}", resp);
            }
        }
    }

    #[test]
    fn param_decoders_are_total_and_what_decodes_re_encodes(p in packet_on(2), junk in prop::collection::vec(any::<u8>(), 0..40)) {
        for bytes in [&p[..], &junk[..]] {
            if let Ok(req) = decode_param_request(bytes) {
                prop_assert!(same_packet(&encode_param_request(&req).unwrap(), bytes), "{:?}", req);
            }
            if let Ok(resp) = decode_param_response(bytes) {
                prop_assert!(same_packet(&encode_param_response(&resp).unwrap(), bytes), "{:?}", resp);
            }
        }
    }

    #[test]
    fn log_values_survive_a_data_packet(values in prop::collection::vec(log_type().prop_flat_map(value_of), 0..=6)) {
        let data = encode_log_values(&values).unwrap();
        let types: Vec<ValueType> = values.iter().map(Value::ty).collect();
        let back = decode_log_values(&types, &data).unwrap();
        prop_assert!(back.iter().zip(&values).all(|(a, b)| a.same_bits(b)) && back.len() == values.len());
    }

    #[test]
    fn values_from_their_bytes_and_from_f64(v in any_type().prop_flat_map(value_of)) {
        prop_assert!(Value::from_bytes(v.ty(), &v.to_bytes()).unwrap().same_bits(&v));
        let f = v.as_f64();
        if f.is_finite() && !matches!(v, Value::U64(_) | Value::I64(_)) {
            let again = Value::from_f64(v.ty(), f).unwrap();
            // The firmware's FP16 makes no subnormals: below 2^-14 it gives 0, or at 2^-15 (its
            // exponent test is off by one) a value with a zero exponent field.
            let flushed = matches!((v, again), (Value::F16(b), Value::F16(a)) if b & 0x7C00 == 0 && a & 0x7C00 == 0);
            prop_assert!(again.same_bits(&v) || flushed || (again.as_f64() == 0.0 && f == 0.0), "{:?} -> {:?}", v, again);
        }
    }

    #[test]
    fn integers_take_whole_numbers_in_range_only(ty in any_type().prop_filter("int", |t| !t.is_float()), x in -1e20f64..1e20) {
        match Value::from_f64(ty, x) {
            Ok(v) => prop_assert_eq!(v.as_f64(), x),
            Err(_) => {
                let whole = x.fract() == 0.0;
                let fits = Value::from_f64(ty, x.trunc()).is_ok();
                prop_assert!(!whole || !fits);
            }
        }
    }

    #[test]
    fn fp16_rounds_within_half_a_step(x in -65_000.0f32..65_000.0) {
        let back = f32_from_fp16(fp16_from_f32(x));
        if x.abs() >= 2f32.powi(-14) {
            prop_assert!((back - x).abs() <= x.abs() * 2f32.powi(-11) * 1.0001, "{} -> {}", x, back);
        } else {
            prop_assert_eq!(back, 0.0);
        }
    }
}
