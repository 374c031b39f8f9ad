//! Vehicle telemetry decoders: BATTERY_STATUS, STATUSTEXT (chunked) and RADIO_STATUS, built by
//! hand and by our builders, through the wire; invalid values; the text assembler and the
//! repeat folding.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_link::mav::common::{BATTERY_STATUS_DATA, MavSeverity, RADIO_STATUS_DATA, STATUSTEXT_DATA};
use skein_link::mav::{
    BatteryStatus, Endpoint, MavCodec, MavMessage, RadioStatus, STATUSTEXT_TIMEOUT_NS, StatusText, StatusTextAssembler,
    StatusTextChunk, TEXT_REPEAT_WINDOW_NS, TextRepeats, VehicleReport, battery_status, radio_status, sik_rssi_dbm,
    statustext, sys_status, vehicle_report,
};

const MS: u64 = 1_000_000;

/// `msg` encoded by a vehicle and decoded by the station.
fn through_the_wire(msg: &MavMessage) -> MavMessage {
    let mut tx = MavCodec::new(Endpoint::autopilot(1), None);
    let mut rx = MavCodec::new(Endpoint::GCS, None);
    let mut frames = rx.decode_datagram(&tx.encode(msg, 0).unwrap());
    assert_eq!(frames.len(), 1);
    frames.pop().unwrap().unwrap().1
}

fn battery(msg: &MavMessage) -> BatteryStatus {
    match vehicle_report(&through_the_wire(msg)) {
        Some(VehicleReport::BatteryStatus(b)) => b,
        other => panic!("{other:?}"),
    }
}

fn raw_battery(voltages: [u16; 10], voltages_ext: [u16; 4], remaining: i8, current_ca: i16) -> MavMessage {
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        voltages,
        voltages_ext,
        battery_remaining: remaining,
        current_battery: current_ca,
        id: 2,
        ..Default::default()
    })
}

#[test]
fn battery_status_sums_the_valid_cells_with_the_extension_cells() {
    let mut v = [u16::MAX; 10];
    v[..4].copy_from_slice(&[4000, 4010, 4020, 4030]);
    let b = battery(&raw_battery(v, [0; 4], 77, 1234));
    assert_eq!(
        b,
        BatteryStatus { id: 2, volts: Some(16.06), cells: 4, remaining_pct: Some(77), current_a: Some(12.34) }
    );
    // A 14S pack: cells 11-14 in voltages_ext (0 = unused).
    let b = battery(&raw_battery([3700; 10], [3700, 3710, 0, 0], 50, -1));
    assert_eq!((b.cells, b.current_a), (12, None));
    assert!((b.volts.unwrap() - 44.41).abs() < 1e-9, "{b:?}");
    let b = battery(&raw_battery([3700; 10], [3700; 4], 50, -1));
    assert!((b.volts.unwrap() - 51.8).abs() < 1e-9 && b.cells == 14, "{b:?}");
}

#[test]
fn battery_status_total_in_cell_zero_also_split_above_65_volts() {
    let mut v = [u16::MAX; 10];
    v[0] = 22_200;
    assert_eq!(battery(&raw_battery(v, [0; 4], -1, -1)).volts, Some(22.2));
    // PX4 splits a total above 65.534 V: cell 0 = UINT16_MAX - 1, cell 1 = the rest.
    v[0] = u16::MAX - 1;
    v[1] = 4466;
    assert_eq!(battery(&raw_battery(v, [0; 4], -1, -1)).volts, Some(70.0));
}

#[test]
fn battery_status_invalid_values_are_none() {
    let b = battery(&raw_battery([u16::MAX; 10], [0; 4], -1, -1));
    assert_eq!(b, BatteryStatus { id: 2, volts: None, cells: 0, remaining_pct: None, current_a: None });
    for garbage in [-2i8, -128, 101, 127] {
        assert_eq!(battery(&raw_battery([4000; 10], [0; 4], garbage, -1)).remaining_pct, None, "{garbage}");
    }
    let Some(VehicleReport::Battery { remaining_pct, .. }) = vehicle_report(&sys_status_raw(12_000, 120)) else {
        panic!()
    };
    assert_eq!(remaining_pct, None, "SYS_STATUS battery_remaining 120 is not a percentage");
}

fn sys_status_raw(mv: u16, remaining: i8) -> MavMessage {
    let mut m = sys_status(f64::from(mv) / 1000.0, None);
    if let MavMessage::SYS_STATUS(s) = &mut m {
        s.battery_remaining = remaining;
    }
    m
}

#[test]
fn battery_status_builder_fills_the_slots_as_common_xml_says() {
    let MavMessage::BATTERY_STATUS(b) = battery_status(0, &[4.1, 4.0, 3.9, 4.2], Some(64), None) else { panic!() };
    assert_eq!(&b.voltages[..5], &[4100, 4000, 3900, 4200, u16::MAX]);
    assert_eq!((b.voltages_ext, b.battery_remaining, b.current_battery, b.temperature), ([0; 4], 64, -1, i16::MAX));
    assert_eq!((b.current_consumed, b.energy_consumed, b.time_remaining), (-1, -1, 0));
    let b12 = battery(&battery_status(0, &[3.8; 12], None, Some(25.5)));
    assert_eq!((b12.cells, b12.remaining_pct, b12.current_a), (12, None, Some(25.5)));
    // A cell measured at 0 V goes out as 1 mV: 0 would mean "unused" in voltages_ext.
    let MavMessage::BATTERY_STATUS(b) = battery_status(0, &[3.8; 11].map(|v| v * 0.0), None, None) else { panic!() };
    assert_eq!((b.voltages[0], b.voltages_ext[0]), (1, 1));
}

fn chunks(msgs: &[MavMessage]) -> Vec<StatusTextChunk> {
    msgs.iter()
        .map(|m| match vehicle_report(&through_the_wire(m)) {
            Some(VehicleReport::StatusText(c)) => c,
            other => panic!("{other:?}"),
        })
        .collect()
}

fn assemble(t_ns: u64, chunks: &[StatusTextChunk]) -> (StatusTextAssembler, Vec<StatusText>) {
    let mut a = StatusTextAssembler::new();
    let mut out = Vec::new();
    for c in chunks {
        a.push(t_ns, c, &mut out);
    }
    (a, out)
}

#[test]
fn a_single_chunk_text_is_nul_padded_and_shown_at_once() {
    let [c] = chunks(&statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe enabled: no offboard\t", 0))[..] else {
        panic!()
    };
    assert_eq!((c.severity, c.id, c.chunk_seq, c.ends_message()), (2, 0, 0, true));
    assert_eq!(c.bytes(), b"Failsafe enabled: no offboard\t");
    let (a, out) = assemble(0, &[c]);
    assert!(!a.is_open());
    assert_eq!(
        out,
        [StatusText { severity: 2, text: "Failsafe enabled: no offboard".into(), missing_chunks: 0 }],
        "PX4's trailing tab is dropped"
    );
}

#[test]
fn a_hand_built_text_field_without_nul_is_fifty_bytes() {
    let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_INFO,
        text: [b'a'; 50].into(),
        id: 0,
        chunk_seq: 0,
    });
    let [c] = chunks(&[msg])[..] else { panic!() };
    assert_eq!((c.bytes().len(), c.ends_message()), (50, false));
    let (_, out) = assemble(0, &[c]);
    assert_eq!(out[0].text, "a".repeat(50), "id 0: one chunk, shown at once even without a NUL");
}

#[test]
fn chunked_texts_are_joined_also_across_a_split_character() {
    // 3 chunks, and 'é' (2 bytes) straddling the first boundary.
    let text = format!("{}é{}", "x".repeat(49), "y".repeat(70));
    let msgs = statustext(MavSeverity::MAV_SEVERITY_WARNING, &text, 7);
    assert_eq!(msgs.len(), 3);
    let cs = chunks(&msgs);
    assert_eq!(cs.iter().map(|c| (c.id, c.chunk_seq)).collect::<Vec<_>>(), [(7, 0), (7, 1), (7, 2)]);
    let (a, out) = assemble(0, &cs[..2]);
    assert!(out.is_empty() && a.is_open());
    let (_, out) = assemble(0, &cs);
    assert_eq!(out, [StatusText { severity: 4, text, missing_chunks: 0 }]);
}

#[test]
fn a_text_filling_its_last_chunk_ends_at_the_timeout_or_at_the_next_text() {
    let text = "z".repeat(100);
    let cs = chunks(&statustext(MavSeverity::MAV_SEVERITY_INFO, &text, 3));
    let (mut a, out) = assemble(10 * MS, &cs);
    assert!(out.is_empty(), "PX4 sends no empty chunk after a full one");
    let mut out = Vec::new();
    a.tick(10 * MS + STATUSTEXT_TIMEOUT_NS - 1, &mut out);
    assert!(out.is_empty());
    a.tick(10 * MS + STATUSTEXT_TIMEOUT_NS, &mut out);
    assert_eq!(out, [StatusText { severity: 6, text: text.clone(), missing_chunks: 0 }]);
    // Or a chunk of another text closes it at once, before that text.
    let (_, out) = assemble(0, &[cs[0], cs[1], chunks(&statustext(MavSeverity::MAV_SEVERITY_INFO, "next", 4))[0]]);
    assert_eq!(out.iter().map(|t| t.text.as_str()).collect::<Vec<_>>(), [text.as_str(), "next"]);
}

#[test]
fn a_lost_chunk_shows_as_an_ellipsis() {
    let cs =
        chunks(&statustext(MavSeverity::MAV_SEVERITY_ERROR, &format!("{}{}tail", "a".repeat(50), "b".repeat(50)), 9));
    let (_, out) = assemble(0, &[cs[0], cs[2]]);
    assert_eq!(out, [StatusText { severity: 3, text: format!("{}…tail", "a".repeat(50)), missing_chunks: 1 }]);
}

#[test]
fn control_characters_cannot_reach_the_terminal() {
    let cs = chunks(&statustext(MavSeverity::MAV_SEVERITY_INFO, "bad\x1b[2Jthing\r\n\t ", 0));
    let (_, out) = assemble(0, &cs);
    assert_eq!(out[0].text, "bad [2Jthing");
    let (_, out) = assemble(0, &[StatusTextChunk::new(6, 0, 0, &[0xff, b'o', b'k'])]);
    assert_eq!(out[0].text, "\u{fffd}ok", "invalid UTF-8 is replaced, not refused");
}

#[test]
fn long_texts_are_cut_at_a_character_boundary() {
    let msgs = statustext(MavSeverity::MAV_SEVERITY_INFO, &"é".repeat(1000), 5);
    assert_eq!(msgs.len(), 16);
    let (_, out) = assemble(0, &chunks(&msgs));
    assert_eq!(out[0].text, "é".repeat(400));
}

#[test]
fn repeats_within_a_second_fold_into_one_line() {
    let mut r = TextRepeats::new();
    let mut out = Vec::new();
    let say = |r: &mut TextRepeats, t: u64, text: &str, out: &mut Vec<(u8, String)>| r.offer(t, 2, text.into(), out);
    say(&mut r, 0, "Failsafe enabled: no offboard", &mut out);
    say(&mut r, 100 * MS, "Failsafe enabled: no offboard", &mut out);
    say(&mut r, 200 * MS, "Failsafe enabled: no offboard", &mut out);
    say(&mut r, 300 * MS, "Landing detected", &mut out);
    assert_eq!(out, [(2, "Failsafe enabled: no offboard".into()), (2, "Landing detected".into())]);
    out.clear();
    r.tick(TEXT_REPEAT_WINDOW_NS - 1, &mut out);
    assert!(out.is_empty());
    r.tick(TEXT_REPEAT_WINDOW_NS, &mut out);
    assert_eq!(out, [(2, "Failsafe enabled: no offboard (x2)".into())], "two more times");
    // The window restarted at that line: a third repeat is counted again, not shown.
    out.clear();
    say(&mut r, TEXT_REPEAT_WINDOW_NS + 500 * MS, "Failsafe enabled: no offboard", &mut out);
    assert!(out.is_empty());
    r.tick(2 * TEXT_REPEAT_WINDOW_NS, &mut out);
    assert_eq!(out, [(2, "Failsafe enabled: no offboard (x1)".into())]);
    // A quiet window forgets: the text is shown again when it comes back.
    out.clear();
    r.tick(3 * TEXT_REPEAT_WINDOW_NS, &mut out);
    say(&mut r, 3 * TEXT_REPEAT_WINDOW_NS + 1, "Failsafe enabled: no offboard", &mut out);
    assert_eq!(out, [(2, "Failsafe enabled: no offboard".into())]);
    // The same words at another severity are another text.
    out.clear();
    r.offer(3 * TEXT_REPEAT_WINDOW_NS + 2, 6, "Failsafe enabled: no offboard".into(), &mut out);
    assert_eq!(out.len(), 1);
}

#[test]
fn radio_status_decodes_sik_units_and_unknowns() {
    let msg = radio_status(Some(180), Some(120), Some(40), None, 17, 3);
    let Some(VehicleReport::RadioStatus(r)) = vehicle_report(&through_the_wire(&msg)) else { panic!() };
    assert_eq!(
        r,
        RadioStatus {
            rssi: Some(180),
            remrssi: Some(120),
            noise: Some(40),
            remnoise: None,
            txbuf_pct: 100,
            rxerrors: 17,
            fixed: 3
        }
    );
    assert!((r.sik_weakest_dbm().unwrap() - (120.0 / 1.9 - 127.0)).abs() < 1e-12, "the remote end is weaker");
    assert_eq!(sik_rssi_dbm(0), -120.0, "limited to -120 dBm");
    assert_eq!(sik_rssi_dbm(254), 0.0, "limited to 0 dBm");
    let raw = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA { rssi: 255, remrssi: 255, ..Default::default() });
    let Some(VehicleReport::RadioStatus(r)) = vehicle_report(&raw) else { panic!() };
    assert_eq!((r.rssi, r.remrssi, r.sik_weakest_dbm()), (None, None, None));
}

fn arb_chunk() -> impl Strategy<Value = StatusTextChunk> {
    (0u8..8, 0u16..4, 0u8..20, proptest::collection::vec(any::<u8>(), 0..60))
        .prop_map(|(sev, id, seq, bytes)| StatusTextChunk::new(sev, id, seq, &bytes))
}

proptest! {
    #[test]
    fn battery_status_round_trip(cells in proptest::collection::vec(0.001f64..65.0, 0..15), pct in proptest::option::of(0u8..=100), amps in proptest::option::of(0.0f64..300.0), id in any::<u8>()) {
        let b = battery(&battery_status(id, &cells, pct, amps));
        let kept = &cells[..cells.len().min(14)];
        let mv: u32 = kept.iter().map(|v| ((v * 1000.0).round() as u32).clamp(1, 65534)).sum();
        prop_assert_eq!(b.id, id);
        prop_assert_eq!(b.cells as usize, kept.len());
        prop_assert_eq!(b.volts, (!kept.is_empty()).then(|| f64::from(mv) / 1000.0));
        prop_assert_eq!(b.remaining_pct, pct);
        prop_assert_eq!(b.current_a, amps.map(|a| (a * 100.0).round() / 100.0));
    }

    #[test]
    fn any_battery_status_decodes_to_sane_numbers(v in proptest::array::uniform10(any::<u16>()), ext in proptest::array::uniform4(any::<u16>()), rem in any::<i8>(), cur in any::<i16>()) {
        let b = battery(&raw_battery(v, ext, rem, cur));
        prop_assert!(b.volts.is_none_or(|x| x.is_finite() && (0.0..=14.0 * 65.535).contains(&x)));
        prop_assert!(b.remaining_pct.is_none_or(|p| p <= 100));
        prop_assert_eq!(b.current_a.is_none(), cur == -1);
    }

    #[test]
    fn statustext_round_trip(text in "\\PC{0,200}", id in 1u16.., sev in 0u8..8) {
        let severity = [
            MavSeverity::MAV_SEVERITY_EMERGENCY, MavSeverity::MAV_SEVERITY_ALERT, MavSeverity::MAV_SEVERITY_CRITICAL,
            MavSeverity::MAV_SEVERITY_ERROR, MavSeverity::MAV_SEVERITY_WARNING, MavSeverity::MAV_SEVERITY_NOTICE,
            MavSeverity::MAV_SEVERITY_INFO, MavSeverity::MAV_SEVERITY_DEBUG,
        ][usize::from(sev)];
        let (mut a, mut out) = assemble(0, &chunks(&statustext(severity, &text, id)));
        a.tick(STATUSTEXT_TIMEOUT_NS, &mut out);
        let want = text.trim_end_matches(|c: char| c.is_whitespace() || c.is_control());
        let want: String = want.chars().map(|c| if c.is_control() { ' ' } else { c }).collect();
        prop_assert_eq!(out, vec![StatusText { severity: sev, text: want, missing_chunks: 0 }]);
    }

    #[test]
    fn any_chunks_in_any_order_give_bounded_texts(cs in proptest::collection::vec(arb_chunk(), 0..40), gaps in proptest::collection::vec(0u64..2_000, 40)) {
        let mut a = StatusTextAssembler::new();
        let mut out = Vec::new();
        let mut t = 0;
        for (c, dt) in cs.iter().zip(gaps) {
            t += dt * MS;
            a.tick(t, &mut out);
            a.push(t, c, &mut out);
        }
        a.tick(t + STATUSTEXT_TIMEOUT_NS, &mut out);
        prop_assert!(!a.is_open());
        prop_assert!(out.len() <= cs.len());
        for s in &out {
            prop_assert!(s.severity < 8 && s.missing_chunks < 16);
            prop_assert!(s.text.len() <= 16 * 50 * 3, "{}", s.text.len());
            prop_assert!(!s.text.chars().any(char::is_control));
        }
    }

    #[test]
    fn repeats_never_lose_a_count(texts in proptest::collection::vec((0u8..3, 0u64..400), 1..60)) {
        // Every offered text is either shown, or counted in exactly one (xN) line.
        let mut r = TextRepeats::new();
        let mut out = Vec::new();
        let mut t = 0;
        for (which, dt) in &texts {
            t += dt * MS;
            r.offer(t, 6, format!("text {which}"), &mut out);
        }
        r.tick(t + TEXT_REPEAT_WINDOW_NS, &mut out);
        r.tick(t + 2 * TEXT_REPEAT_WINDOW_NS, &mut out);
        let said: u32 = out.iter().map(|(_, s)| match s.rsplit_once(" (x") {
            Some((_, n)) => n.trim_end_matches(')').parse::<u32>().unwrap(),
            None => 1,
        }).sum();
        prop_assert_eq!(said as usize, texts.len());
    }
}
