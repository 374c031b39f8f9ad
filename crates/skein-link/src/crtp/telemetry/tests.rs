//! The client against a fake Crazyflie built from the codec's other direction (request
//! decoders, response encoders): whole connections on simulated time, with losses.

use super::*;
use crate::crtp::{
    LOG_CMD_CREATE_V2, LOG_CMD_START, LogData, LogResponse, ParamRequest, ParamResponse, TocItem, ValueType,
    decode_log_request, decode_param_request, encode_log_response, encode_log_values, encode_param_response,
};

const MS: u64 = 1_000_000;

/// A block on the fake drone: id, (TOC id, type) of each variable, period (ms), next due (ms).
type FakeBlock = (u8, Vec<(u16, ValueType)>, Option<u64>, u64);

/// A drone with a log TOC, a parameter table, blocks and a loss pattern.
struct Fake {
    log: Vec<TocItem>,
    params: Vec<(TocItem, Value)>,
    blocks: Vec<FakeBlock>,
    /// Drop the n-th request (1-based) of those received.
    drop: Vec<usize>,
    received: usize,
    deaf: bool,
    t_ms: u64,
}

fn item(id: u16, type_code: u8, full: &str) -> TocItem {
    let (group, name) = full.split_once('.').unwrap();
    TocItem { id, type_code, group: group.into(), name: name.into() }
}

impl Fake {
    fn new(log_names: &[(&str, u8)]) -> Self {
        let log = log_names.iter().enumerate().map(|(i, (n, t))| item(u16::try_from(i).unwrap(), *t, n)).collect();
        let params = vec![
            (item(0, 0x28, "commander.enHighLevel"), Value::U8(0)),
            (item(1, 0x28, "stabilizer.estimator"), Value::U8(0)),
            (item(2, 0x66, "firmware.ro"), Value::F32(1.0)),
        ];
        Self { log, params, blocks: Vec::new(), drop: Vec::new(), received: 0, deaf: false, t_ms: 0 }
    }

    /// With `log` and `param` more entries, as many as a whole firmware has.
    fn with_extra(mut self, log: usize, param: usize) -> Self {
        for i in 0..log {
            let id = u16::try_from(self.log.len()).unwrap();
            self.log.push(item(id, 7, &format!("extra{}.v{i}", i / 10)));
        }
        for i in 0..param {
            let id = u16::try_from(self.params.len()).unwrap();
            self.params.push((item(id, 0x08, &format!("extra{}.p{i}", i / 10)), Value::U8(0)));
        }
        self
    }

    fn value(&self, id: u16) -> Value {
        match self.log[usize::from(id)].name.as_str() {
            "vbat" => Value::F32(3.9),
            "state" => Value::I8(0),
            "info" => Value::U16(INFO_ARMED | 0x01),
            "rssi" => Value::U8(42),
            "z" => Value::F32(1.25),
            _ => Value::F32(0.5),
        }
    }

    fn answer(&mut self, packet: &[u8]) -> Option<Vec<u8>> {
        self.received += 1;
        if self.deaf || self.drop.contains(&self.received) {
            return None;
        }
        match port_of(packet[0]) {
            PORT_LOG => self.log_answer(decode_log_request(packet).unwrap()),
            PORT_PARAM => self.param_answer(decode_param_request(packet).unwrap()),
            _ => None,
        }
    }

    fn log_answer(&mut self, req: LogRequest) -> Option<Vec<u8>> {
        let control = |command, block_id, result| LogResponse::Control { command, block_id, result };
        let resp = match req {
            LogRequest::TocInfo => LogResponse::TocInfo {
                count: u16::try_from(self.log.len()).unwrap(),
                crc: 0xC0FFEE,
                max_blocks: 16,
                max_ops: 128,
            },
            LogRequest::TocItem { id } => {
                self.log.get(usize::from(id)).cloned().map_or(LogResponse::NoSuchItem, LogResponse::TocItem)
            }
            LogRequest::Reset => {
                self.blocks.clear();
                control(LOG_CMD_RESET, 0, 0)
            }
            LogRequest::CreateBlock { block_id, vars } => {
                self.blocks.push((block_id, vars.iter().map(|v| (v.toc_id, v.fetch_as)).collect(), None, 0));
                control(LOG_CMD_CREATE_V2, block_id, 0)
            }
            LogRequest::StartBlock { block_id, period_10ms } => {
                let b = self.blocks.iter_mut().find(|b| b.0 == block_id)?;
                b.2 = Some(u64::from(period_10ms) * 10);
                control(LOG_CMD_START, block_id, 0)
            }
            other => panic!("unexpected {other:?}"),
        };
        encode_log_response(&resp).ok()
    }

    fn param_answer(&mut self, req: ParamRequest) -> Option<Vec<u8>> {
        let resp = match req {
            ParamRequest::TocInfo => {
                ParamResponse::TocInfo { count: u16::try_from(self.params.len()).unwrap(), crc: 0xBEEF }
            }
            ParamRequest::TocItem { id } => ParamResponse::TocItem(self.params.get(usize::from(id))?.0.clone()),
            ParamRequest::Read { id } => {
                ParamResponse::Read { id, value: Ok(self.params[usize::from(id)].1.to_bytes()) }
            }
            ParamRequest::Write { id, value } => {
                let p = &mut self.params[usize::from(id)];
                p.1 = Value::from_bytes(p.1.ty(), &value).unwrap();
                ParamResponse::Write { id, value }
            }
            ParamRequest::GetExtendedType { .. } => return None,
        };
        encode_param_response(&resp).ok()
    }

    /// Data of every started block due by `t_ms`.
    fn data(&mut self, t_ms: u64) -> Vec<Vec<u8>> {
        self.t_ms = t_ms;
        let mut out = Vec::new();
        for i in 0..self.blocks.len() {
            let (id, vars, period, next) = self.blocks[i].clone();
            let Some(period) = period.filter(|_| !self.deaf && t_ms >= next) else { continue };
            let values: Vec<Value> = vars.iter().map(|(tid, _)| self.value(*tid)).collect();
            let data = LogData {
                block_id: id,
                timestamp_ms: u32::try_from(t_ms).unwrap(),
                data: encode_log_values(&values).unwrap(),
            };
            out.push(encode_log_response(&LogResponse::Data(data)).unwrap());
            self.blocks[i].3 = t_ms + period;
        }
        out
    }
}

const FULL: [(&str, u8); 10] = [
    ("stateEstimate.x", 7),
    ("stateEstimate.y", 7),
    ("stateEstimate.z", 7),
    ("stateEstimate.vx", 7),
    ("stateEstimate.vy", 7),
    ("stateEstimate.vz", 7),
    ("pm.vbat", 7),
    ("pm.state", 4),
    ("supervisor.info", 2),
    ("radio.rssi", 1),
];

/// Run `client` against `fake` for `ms` of 10 ms ticks: requests go, answers come back at the
/// next tick, as over a link polled every 10 ms.
fn run(client: &mut TelemetryClient, fake: &mut Fake, from_ms: u64, ms: u64) -> Vec<Telemetry> {
    run_ticks(client, fake, from_ms, ms, 10)
}

/// [`run`] with a link tick of `tick_ms`.
fn run_ticks(client: &mut TelemetryClient, fake: &mut Fake, from_ms: u64, ms: u64, tick_ms: usize) -> Vec<Telemetry> {
    let mut telemetry = Vec::new();
    let mut answers: Vec<Vec<u8>> = Vec::new();
    for t in (from_ms..from_ms + ms).step_by(tick_ms) {
        for a in answers.drain(..) {
            assert_ne!(client.handle(t * MS, &a, &mut telemetry), Incoming::Rejected);
        }
        let mut packets = Vec::new();
        client.transmit(t * MS, &mut packets, &mut telemetry);
        answers.extend(packets.iter().filter_map(|p| fake.answer(p)));
        answers.extend(fake.data(t));
    }
    telemetry
}

fn texts(t: &[Telemetry]) -> Vec<&str> {
    t.iter().filter_map(|t| if let Telemetry::Text { text, .. } = t { Some(text.as_str()) } else { None }).collect()
}

#[test]
fn a_connection_fetches_starts_sets_and_reports() {
    let cfg = TelemetryConfig { params: vec![("stabilizer.estimator".into(), 2.0)], ..TelemetryConfig::default() };
    let mut client = TelemetryClient::new(cfg, TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL);
    let t = run(&mut client, &mut fake, 0, 2_000);
    let s = client.stats();
    assert!(client.is_ready(), "{s:?}");
    assert_eq!((s.toc_items_fetched, s.toc_cache_hits, s.retries, s.rejected), (13, 0, 0, 0));
    assert_eq!(fake.params[1].1, Value::U8(2), "the parameter was set");
    assert_eq!(client.param_value("stabilizer.estimator"), Some(Value::U8(2)));
    assert!(texts(&t).iter().any(|x| x.contains("stabilizer.estimator = 2")), "{:?}", texts(&t));
    let states = t.iter().filter(|t| matches!(t, Telemetry::State { .. })).count();
    let batteries =
        t.iter().filter(|t| matches!(t, Telemetry::Battery { volts, .. } if (*volts - 3.9).abs() < 1e-6)).count();
    assert!(states > 30 && batteries > 5, "{states} states, {batteries} batteries over 2 s");
    assert!(t.iter().any(|t| matches!(t, Telemetry::State { state, .. } if (state.pos_world.z - 1.25).abs() < 1e-6)));
    assert!(t.iter().any(|t| matches!(t, Telemetry::Status { armed: Some(true), landed: None, .. })));
    assert!(
        t.iter()
            .any(|t| matches!(t, Telemetry::LinkQuality { rssi_dbm: Some(r), quality_pct: None, .. } if *r == -42.0))
    );
    assert_eq!(client.take_new_tocs().len(), 2);
    assert!(client.logs_rssi());
}

#[test]
fn a_known_crc_saves_the_fetch() {
    let mut first = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL);
    run(&mut first, &mut fake, 0, 1_000);
    let mut second = TelemetryClient::new(TelemetryConfig::default(), first.cache().clone()).unwrap();
    run(&mut second, &mut Fake::new(&FULL), 0, 1_000);
    let (a, b) = (first.stats(), second.stats());
    assert_eq!((b.toc_cache_hits, b.toc_items_fetched, b.toc_packets_sent), (2, 0, 2));
    assert_eq!(a.toc_packets_sent, 2 + 13);
    assert!(b.ready_ns < a.ready_ns, "{:?} vs {:?}", b.ready_ns, a.ready_ns);
    assert!(second.take_new_tocs().is_empty());
}

#[test]
fn lost_requests_are_sent_again() {
    let mut client = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL);
    fake.drop = vec![1, 2, 4, 9];
    run(&mut client, &mut fake, 0, 3_000);
    let s = client.stats();
    assert!(client.is_ready() && s.retries >= 4, "{s:?}");
    assert_eq!(s.toc_items_fetched, 13);
}

#[test]
fn older_firmware_loses_variables_and_parameters_with_one_text_each() {
    let cfg = TelemetryConfig {
        params: vec![("no.such".into(), 1.0), ("stabilizer.nope".into(), 1.0)],
        ..TelemetryConfig::default()
    };
    let mut client = TelemetryClient::new(cfg, TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL[..8]);
    let t = run(&mut client, &mut fake, 0, 1_500);
    let x = texts(&t);
    assert_eq!(x.iter().filter(|x| x.contains("supervisor.info, radio.rssi")).count(), 1, "{x:?}");
    assert_eq!(x.iter().filter(|x| x.contains("no.such, stabilizer.nope")).count(), 1, "{x:?}");
    assert!(client.is_ready() && !client.logs_rssi());
    assert!(t.iter().any(|t| matches!(t, Telemetry::Battery { .. })));
    assert!(!t.iter().any(|t| matches!(t, Telemetry::Status { .. })));
}

#[test]
fn silence_sets_the_blocks_up_again() {
    let mut client = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL);
    run(&mut client, &mut fake, 0, 1_000);
    fake.deaf = true;
    let t = run(&mut client, &mut fake, 1_000, 2_000);
    assert!(texts(&t).iter().any(|x| x.contains("set up again")), "{:?}", texts(&t));
    fake.deaf = false;
    fake.blocks.clear(); // the firmware reset its logging while it heard nothing
    let t = run(&mut client, &mut fake, 3_000, 3_000);
    let s = client.stats();
    assert_eq!((s.restarts, s.toc_items_fetched), (1, 13), "the TOC is not fetched again: {s:?}");
    assert!(t.iter().any(|t| matches!(t, Telemetry::State { t_ns, .. } if *t_ns > 4_500 * MS)), "data flows again");
}

#[test]
fn bad_periods_and_bad_packets() {
    let cfg = TelemetryConfig { state_period_ms: 15, ..TelemetryConfig::default() };
    assert_eq!(
        TelemetryClient::new(cfg, TocCache::new()).unwrap_err(),
        TelemetryError::Period { field: "state_period_ms", ms: 15 }
    );
    let cfg = TelemetryConfig { status_period_ms: 2550, ..TelemetryConfig::default() };
    assert!(TelemetryClient::new(cfg, TocCache::new()).is_err());
    let mut client = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    let mut out = Vec::new();
    assert_eq!(client.handle(0, &[0x5E, 1], &mut out), Incoming::Rejected);
    assert_eq!(client.handle(0, &[0x2C, 9], &mut out), Incoming::Rejected);
    assert_eq!(client.handle(0, &[0xFF], &mut out), Incoming::Other);
    assert_eq!(client.handle(0, &[], &mut out), Incoming::Other);
    let data = encode_log_response(&LogResponse::Data(LogData { block_id: 1, timestamp_ms: 5, data: vec![] })).unwrap();
    assert_eq!(client.handle(0, &data, &mut out), Incoming::Used);
    assert_eq!((client.stats().rejected, client.stats().log_dropped), (2, 1), "data of no block of ours");
    assert!(out.is_empty());
}

#[test]
fn a_silent_drone_is_asked_again_and_again_and_that_is_told_once() {
    let mut client = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    let mut fake = Fake::new(&FULL);
    fake.deaf = true;
    let t = run(&mut client, &mut fake, 0, 15_000);
    assert_eq!(texts(&t).iter().filter(|x| x.contains("no answer")).count(), 1);
    assert!(client.stats().packets_sent >= 15, "{:?}", client.stats());
    assert!(client.stats().packets_sent <= 20, "at most one reset a second: {:?}", client.stats());
    assert!(!client.is_ready());
}

#[test]
fn a_firmware_sized_table_takes_seconds_to_fetch_and_a_tick_from_the_cache() {
    // bitcraze/crazyflie-firmware declares 626 log variables and 405 parameters in all (a
    // build has most of them); at the station's 20 ms link tick, 8 requests a tick.
    let fake = || Fake::new(&FULL).with_extra(616, 402);
    let mut first = TelemetryClient::new(TelemetryConfig::default(), TocCache::new()).unwrap();
    run_ticks(&mut first, &mut fake(), 0, 5_000, 20);
    let mut second = TelemetryClient::new(TelemetryConfig::default(), first.cache().clone()).unwrap();
    run_ticks(&mut second, &mut fake(), 0, 1_000, 20);
    let (a, b) = (first.stats(), second.stats());
    let ready_ms = |s: TelemetryStats| s.ready_ns.map(|r| r / MS);
    assert_eq!((a.toc_packets_sent, b.toc_packets_sent), (2 + 626 + 405, 2));
    let (ra, rb) = (ready_ms(a).unwrap(), ready_ms(b).unwrap());
    eprintln!(
        "firmware-sized TOCs: {} TOC packets, ready after {ra} ms; cached: {} packets, {rb} ms",
        a.toc_packets_sent, b.toc_packets_sent
    );
    assert!((2_400..=2_800).contains(&ra) && rb <= 200, "ready after {ra} ms, then {rb} ms");
}

#[test]
fn parameters_are_set_even_when_nothing_can_be_logged() {
    let cfg = TelemetryConfig { params: vec![("stabilizer.estimator".into(), 2.0)], ..TelemetryConfig::default() };
    let mut client = TelemetryClient::new(cfg, TocCache::new()).unwrap();
    let mut fake = Fake::new(&[("other.thing", 1)]);
    let t = run(&mut client, &mut fake, 0, 1_000);
    assert!(client.is_ready());
    assert_eq!(fake.params[1].1, Value::U8(2));
    assert!(texts(&t).iter().any(|x| x.contains("skipped: stateEstimate.x")));
}
