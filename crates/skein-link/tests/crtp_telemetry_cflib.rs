//! Our log and parameter codecs against cflib 0.1.34's own clients (installed into
//! `target/pyenv` by `tests/run.sh`): `tests/python/crtp_telemetry_cflib.py` runs cflib's
//! `Log`, `LogConfig`, `TocFetcher`, `Param` (with its updater and extended-type threads) on
//! a fake Crazyflie that answers with packets from our encoders. We check that every packet
//! cflib sends equals ours byte for byte (headers under mask 0xF3) and decodes with our
//! decoders, that cflib reads our tables as we wrote them (ids, names, C types, read-only,
//! persistent), and that it decodes our log data and parameter answers to our values.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    io::Write,
    path::{Path, PathBuf},
    process::{Command, Stdio},
};

use serde_json::{Value as Json, json};
use skein_link::crtp::{
    LOG_CMD_CREATE_V2, LOG_CMD_RESET, LOG_CMD_START, LogData, LogRequest, LogResponse, LogVarSetting,
    PARAM_EXTENDED_PERSISTENT, PARAM_FLAG_CORE, PARAM_FLAG_EXTENDED, PARAM_FLAG_READ_ONLY, ParamRequest, ParamResponse,
    TocItem, TocKind, Value, ValueType, decode_log_request, decode_param_request, encode_log_request,
    encode_log_response, encode_log_values, encode_param_request, encode_param_response, f32_from_fp16, fp16_from_f32,
};

fn python() -> Option<PathBuf> {
    let from_env = std::env::var_os("SKEIN_PYTHON").map(PathBuf::from);
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    from_env.into_iter().chain([venv]).find(|p| p.exists())
}

fn hex(p: &[u8]) -> String {
    p.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn item(id: u16, type_code: u8, full: &str) -> TocItem {
    let (group, name) = full.split_once('.').unwrap();
    TocItem { id, type_code, group: group.into(), name: name.into() }
}

/// A log table with every log type.
fn log_items() -> Vec<TocItem> {
    let names: [(&str, ValueType); 11] = [
        ("pm.vbat", ValueType::F32),
        ("pm.state", ValueType::I8),
        ("supervisor.info", ValueType::U16),
        ("radio.rssi", ValueType::U8),
        ("stateEstimate.x", ValueType::F32),
        ("stateEstimate.y", ValueType::F32),
        ("stateEstimate.z", ValueType::F32),
        ("test.u32", ValueType::U32),
        ("test.i16", ValueType::I16),
        ("test.i32", ValueType::I32),
        ("test.fp16", ValueType::F16),
    ];
    names.iter().enumerate().map(|(i, (n, t))| item(u16::try_from(i).unwrap(), t.log_code().unwrap(), n)).collect()
}

/// A parameter table with every parameter type and the three flags.
fn param_items() -> Vec<TocItem> {
    let core = PARAM_FLAG_CORE;
    let names: [(&str, u8); 12] = [
        ("commander.enHighLevel", ValueType::U8.param_code() | core),
        ("stabilizer.estimator", ValueType::U8.param_code() | core),
        ("pm.lowVoltage", ValueType::F32.param_code() | core | PARAM_FLAG_EXTENDED),
        ("deck.bcLighthouse4", ValueType::U8.param_code() | PARAM_FLAG_READ_ONLY),
        ("test.i8", ValueType::I8.param_code()),
        ("test.i16", ValueType::I16.param_code()),
        ("test.i32", ValueType::I32.param_code()),
        ("test.i64", ValueType::I64.param_code()),
        ("test.u16", ValueType::U16.param_code()),
        ("test.u32", ValueType::U32.param_code()),
        ("test.u64", ValueType::U64.param_code()),
        ("test.f16", ValueType::F16.param_code()),
    ];
    let mut items: Vec<TocItem> =
        names.iter().enumerate().map(|(i, (n, t))| item(u16::try_from(i).unwrap(), *t, n)).collect();
    items.push(item(12, ValueType::F64.param_code(), "test.f64"));
    items
}

const LOG_CRC: u32 = 0x1234_5678;
const PARAM_CRC: u32 = 0x9ABC_DEF0;

/// The status block's values, and the mixed block's (FP16 fetches, the other integer types).
fn status_values() -> Vec<Value> {
    vec![Value::F32(3.87), Value::I8(3), Value::U16(0x011A), Value::U8(47)]
}

fn mixed_values() -> Vec<Value> {
    vec![
        Value::F16(fp16_from_f32(1.25)),
        Value::U32(4_000_000_000),
        Value::I16(-5),
        Value::I32(-70_000),
        Value::F16(fp16_from_f32(-0.333)),
    ]
}

fn log_packet(r: &LogResponse) -> String {
    hex(&encode_log_response(r).unwrap())
}

fn param_packet(r: &ParamResponse) -> String {
    hex(&encode_param_response(r).unwrap())
}

/// What our simulated Crazyflie would answer, for the script.
fn given() -> Json {
    let control = |command, block_id| log_packet(&LogResponse::Control { command, block_id, result: 0 });
    let data = |block_id, timestamp_ms, values: &[Value]| {
        log_packet(&LogResponse::Data(LogData { block_id, timestamp_ms, data: encode_log_values(values).unwrap() }))
    };
    let items = log_items();
    let count = u16::try_from(items.len()).unwrap();
    let params = param_items();
    json!({
        "log": {
            "reset_answer": control(LOG_CMD_RESET, 0),
            "info": log_packet(&LogResponse::TocInfo { count, crc: LOG_CRC, max_blocks: 16, max_ops: 128 }),
            "items": items.iter().map(|i| log_packet(&LogResponse::TocItem(i.clone()))).collect::<Vec<_>>(),
            "blocks": [
                {
                    "name": "status", "period_ms": 200,
                    "vars": [["pm.vbat", null], ["pm.state", null], ["supervisor.info", null], ["radio.rssi", null]],
                    "create_answer": control(LOG_CMD_CREATE_V2, 1),
                    "start_answer": control(LOG_CMD_START, 1),
                    "data": [data(1, 0x00AB_CDEF, &status_values())],
                },
                {
                    "name": "mixed", "period_ms": 100,
                    "vars": [["stateEstimate.z", "FP16"], ["test.u32", null], ["test.i16", null], ["test.i32", null], ["test.fp16", null]],
                    "create_answer": control(LOG_CMD_CREATE_V2, 2),
                    "start_answer": control(LOG_CMD_START, 2),
                    "data": [data(2, 1234, &mixed_values())],
                },
            ],
        },
        "param": {
            "info": param_packet(&ParamResponse::TocInfo { count: u16::try_from(params.len()).unwrap(), crc: PARAM_CRC }),
            "items": params.iter().map(|i| param_packet(&ParamResponse::TocItem(i.clone()))).collect::<Vec<_>>(),
            "extended_answers": [param_packet(&ParamResponse::ExtendedType { id: 2, value: Ok(PARAM_EXTENDED_PERSISTENT) })],
            "read": { "name": "stabilizer.estimator", "answer": param_packet(&ParamResponse::Read { id: 1, value: Ok(vec![1]) }) },
            "write": { "name": "stabilizer.estimator", "value": 2, "answer": param_packet(&ParamResponse::Write { id: 1, value: vec![2] }) },
        },
    })
}

fn run_peer(py: &Path) -> Json {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/crtp_telemetry_cflib.py");
    let mut child = Command::new(py)
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(given().to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "cflib script failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: Json = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["cflib"], "0.1.34", "the pinned cflib");
    v
}

/// cflib's packets (hex) equal ours, header under mask 0xF3.
fn assert_same(what: &str, theirs: &Json, ours: &[Vec<u8>]) {
    let theirs: Vec<Vec<u8>> = theirs.as_array().unwrap().iter().map(|h| unhex(h.as_str().unwrap())).collect();
    assert_eq!(theirs.len(), ours.len(), "{what}: cflib sent {theirs:02x?}, we would send {ours:02x?}");
    for (t, o) in theirs.iter().zip(ours) {
        let same = t.len() == o.len() && t[0] & 0xF3 == o[0] & 0xF3 && t[1..] == o[1..];
        assert!(same, "{what}: cflib {t:02x?}, ours {o:02x?}");
    }
}

fn log_req(r: &LogRequest) -> Vec<u8> {
    encode_log_request(r).unwrap()
}

fn param_req(r: &ParamRequest) -> Vec<u8> {
    encode_param_request(r).unwrap()
}

/// cflib's view of a table equals ours.
fn assert_table(kind: TocKind, theirs: &Json, ours: &[TocItem]) {
    let theirs = theirs.as_array().unwrap();
    assert_eq!(theirs.len(), ours.len());
    for o in ours {
        let t = theirs.iter().find(|t| t["ident"] == o.id).unwrap_or_else(|| panic!("{} missing", o.full_name()));
        assert_eq!((t["group"].as_str(), t["name"].as_str()), (Some(o.group.as_str()), Some(o.name.as_str())));
        assert_eq!(t["ctype"].as_str(), o.value_type(kind).map(ValueType::c_name), "{}", o.full_name());
        if kind == TocKind::Param {
            assert_eq!(t["access"], u8::from(o.read_only()), "{}", o.full_name());
            assert_eq!(t["extended"], o.type_code & PARAM_FLAG_EXTENDED != 0, "{}", o.full_name());
            assert_eq!(t["persistent"], o.full_name() == "pm.lowVoltage", "{}", o.full_name());
        }
    }
}

#[test]
fn cflib_fetches_our_tables_and_sends_what_we_send() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    let (log, param) = (&peer["log"], &peer["param"]);
    assert_same("log reset", &log["sent"]["reset"], &[log_req(&LogRequest::Reset)]);
    let mut toc_reqs = vec![log_req(&LogRequest::TocInfo)];
    toc_reqs.extend((0..11).map(|id| log_req(&LogRequest::TocItem { id })));
    assert_same("log TOC", &log["sent"]["toc"], &toc_reqs);
    assert_eq!(log["toc_done"], true);
    assert_table(TocKind::Log, &log["toc"], &log_items());
    let mut toc_reqs = vec![param_req(&ParamRequest::TocInfo)];
    toc_reqs.extend((0..13).map(|id| param_req(&ParamRequest::TocItem { id })));
    assert_same("param TOC", &param["sent"]["toc"], &toc_reqs);
    assert_same("extended types", &param["sent"]["extended"], &[param_req(&ParamRequest::GetExtendedType { id: 2 })]);
    assert_eq!(param["toc_done"], true);
    assert_table(TocKind::Param, &param["toc"], &param_items());
    // And our decoders read every request cflib made.
    for v in log["sent"]["toc"].as_array().unwrap() {
        assert!(decode_log_request(&unhex(v.as_str().unwrap())).is_ok());
    }
    for v in param["sent"]["toc"].as_array().unwrap().iter().chain(param["sent"]["extended"].as_array().unwrap()) {
        assert!(decode_param_request(&unhex(v.as_str().unwrap())).is_ok());
    }
}

#[test]
fn cflib_log_blocks_equal_ours_and_it_decodes_our_data() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    let items = log_items();
    let as_stored = |id: usize| LogVarSetting::of(&items[id]).unwrap();
    let fp16 = LogVarSetting { toc_id: 6, fetch_as: ValueType::F16, stored_as: ValueType::F16 };
    let blocks = peer["log"]["blocks"].as_array().unwrap();
    let expected = [
        (1u8, 20u8, vec![as_stored(0), as_stored(1), as_stored(2), as_stored(3)], status_values(), 0x00AB_CDEFu64),
        (2, 10, vec![fp16, as_stored(7), as_stored(8), as_stored(9), as_stored(10)], mixed_values(), 1234),
    ];
    for (b, (id, period_10ms, vars, values, timestamp)) in blocks.iter().zip(expected) {
        assert_eq!(b["id"], id);
        let create = LogRequest::CreateBlock { block_id: id, vars: vars.clone() };
        assert_same("create", &b["create"], &[log_req(&create)]);
        assert_eq!(decode_log_request(&unhex(b["create"][0].as_str().unwrap())), Ok(create));
        assert_same("start", &b["start"], &[log_req(&LogRequest::StartBlock { block_id: id, period_10ms })]);
        assert_eq!(b["started"], true);
        assert_same("stop", &b["stop"], &[log_req(&LogRequest::StopBlock { block_id: id })]);
        assert_same("delete", &b["delete"], &[log_req(&LogRequest::DeleteBlock { block_id: id })]);
        let [sample] = b["data"].as_array().unwrap().as_slice() else { panic!("{}", b["data"]) };
        assert_eq!(sample["timestamp"], timestamp);
        for (v, setting) in values.iter().zip(&vars) {
            let name = items[usize::from(setting.toc_id)].full_name();
            let theirs = sample["values"][&name].as_f64().unwrap_or_else(|| panic!("{name}: {sample}"));
            assert_eq!(theirs, v.as_f64(), "{name}");
        }
    }
    // FP16 as cflib's struct '<e' reads it, from the firmware's rounding.
    assert_eq!(f64::from(f32_from_fp16(fp16_from_f32(1.25))), 1.25);
}

#[test]
fn cflib_reads_and_writes_parameters_as_we_do() {
    let Some(py) = python() else {
        eprintln!("SKIPPED: no Python peers (run ./tests/run.sh, which installs them into target/pyenv)");
        return;
    };
    let peer = run_peer(&py);
    let param = &peer["param"];
    assert_same("read", &param["sent"]["read"], &[param_req(&ParamRequest::Read { id: 1 })]);
    assert_eq!(param["read_value"], "1");
    let write = ParamRequest::Write { id: 1, value: Value::U8(2).to_bytes() };
    assert_same("write", &param["sent"]["write"], &[param_req(&write)]);
    assert_eq!(decode_param_request(&unhex(param["sent"]["write"][0].as_str().unwrap())), Ok(write));
    assert_eq!(param["written_value"], "2");
}
